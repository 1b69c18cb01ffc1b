"""Oriented boxes in the table plane (DESIGN.md section 5), in one module.

An object is a rectangle of its own extents (width along its width axis, height across it),
centred at (x, y), its width axis at `yaw` radians counter-clockwise from the table's +x. At yaw
0 it is the axis-aligned box of the points-only contract, and every function here returns what
the axis-aligned formulas return (the same floating-point operations where both yaws are 0).

- `angular_distance(a, b, symmetry)` is the one comparison of yaws: the smallest turn from a to
  b modulo the category's rotational symmetry (`full`: any turn is the same object, `pi`: a
  half turn is, `none`: only a full turn is). `fold_yaw` maps a yaw to its symmetry's range.
- `corners`, `aabb_half_extents`: the four corners (counter-clockwise) and the half extents of
  the axis-aligned box around an oriented one.
- `overlaps` (the separating-axis test), `overlap_area` (exact: shapely's polygon
  intersection, vectorised over pairs), `inside` (containment in an axis-aligned workspace), on
  numpy arrays of boxes.
- `overlap_area_torch`: the exact overlap area of batches of boxes in torch, differentiable in
  the centres and yaws (Sutherland-Hodgman clipping of one rectangle by the other's four edges,
  then the shoelace formula), for the diffusion model's guidance; tested against shapely.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

Symmetry = Literal["full", "pi", "none"]
SYMMETRIES: tuple[str, ...] = ("full", "pi", "none")
# The turn that maps an object onto itself (0: every turn does).
PERIOD: dict[str, float] = {"full": 0.0, "pi": math.pi, "none": 2.0 * math.pi}


def _period(symmetry: str) -> float:
    try:
        return PERIOD[symmetry]
    except KeyError:
        raise ValueError(f"symmetry {symmetry!r}: expected one of {', '.join(SYMMETRIES)}") from None


def fold_yaw(yaw, symmetry: str) -> np.ndarray:
    """Returns yaw mapped into its symmetry's range: [-pi, pi) for none, [-pi/2, pi/2) for pi,
    0 for full (every yaw of a plate is the same plate)."""
    period = _period(symmetry)
    yaw = np.asarray(yaw, dtype=np.float64)
    if period == 0.0:
        return np.zeros_like(yaw)
    return (yaw + period / 2.0) % period - period / 2.0


def angular_distance(a, b, symmetry: str) -> np.ndarray:
    """Returns the smallest turn (radians, in [0, period / 2]) between yaws a and b modulo the
    symmetry: 0 for full; at most pi/2 for pi; at most pi for none."""
    period = _period(symmetry)
    d = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    if period == 0.0:
        return np.zeros_like(d)
    d = np.abs(d) % period
    return np.minimum(d, period - d)


def _boxes(xy, size, yaw) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    size = np.asarray(size, dtype=np.float64).reshape(-1, 2)
    yaw = np.broadcast_to(np.asarray(yaw, dtype=np.float64), (len(xy),)).astype(np.float64)
    return xy, size, yaw


def _footprint(yaw: np.ndarray) -> np.ndarray:
    """Returns the yaw of each box's footprint: a rectangle is the same one after a half turn, so a
    cup turned to face the left hand (yaw pi) covers exactly its upright box (folded to 0, which
    takes the axis-aligned formulas)."""
    return fold_yaw(yaw, "pi")


def axes(yaw) -> tuple[np.ndarray, np.ndarray]:
    """Returns the unit width axis (cos, sin) and height axis (-sin, cos) of each yaw, (N, 2) each."""
    yaw = np.asarray(yaw, dtype=np.float64).reshape(-1)
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c, s], axis=-1), np.stack([-s, c], axis=-1)


def corners(xy, size, yaw) -> np.ndarray:
    """Returns the (N, 4, 2) corners of N boxes, counter-clockwise from the one at (-w/2, -h/2)."""
    xy, size, yaw = _boxes(xy, size, yaw)
    u, v = axes(yaw)
    hw, hh = size[:, :1] / 2.0, size[:, 1:] / 2.0
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
    return xy[:, None, :] + signs[None, :, :1] * (hw * u)[:, None, :] + signs[None, :, 1:] * (hh * v)[:, None, :]


def aabb_half_extents(size, yaw) -> np.ndarray:
    """Returns the (N, 2) half extents of the axis-aligned boxes around N oriented boxes
    (exactly size / 2 at yaw 0)."""
    size = np.asarray(size, dtype=np.float64).reshape(-1, 2)
    yaw = _footprint(np.broadcast_to(np.asarray(yaw, dtype=np.float64), (len(size),)))
    c, s = np.abs(np.cos(yaw)), np.abs(np.sin(yaw))
    aligned = yaw == 0.0
    half_x = np.where(aligned, size[:, 0] / 2.0, (c * size[:, 0] + s * size[:, 1]) / 2.0)
    half_y = np.where(aligned, size[:, 1] / 2.0, (s * size[:, 0] + c * size[:, 1]) / 2.0)
    return np.stack([half_x, half_y], axis=-1)


def footprints(size, yaw) -> np.ndarray:
    """Returns the (N, 2) width and height of the axis-aligned boxes around N oriented boxes (their
    own extents at yaw 0 and a half turn, to the bit): what a positions-only placement keeps apart."""
    return 2.0 * aabb_half_extents(size, yaw)


def inside(xy, size, yaw, half_extent, tol: float = 1e-6) -> np.ndarray:
    """Returns, per box, whether it lies wholly inside the axis-aligned workspace of
    `half_extent` (2,) centred on the origin."""
    xy, size, yaw = _boxes(xy, size, yaw)
    half = aabb_half_extents(size, yaw)
    limit = np.asarray(half_extent, dtype=np.float64) + tol
    return np.all((xy - half >= -limit) & (xy + half <= limit), axis=-1)


def overlaps(xy_a, size_a, yaw_a, xy_b, size_b, yaw_b, eps: float = 0.0) -> np.ndarray:
    """Returns, per pair (a[i], b[i]), whether the two boxes overlap by more than `eps` along
    every one of their four axes (the separating-axis theorem: two convex polygons are apart
    exactly when one of their edge normals separates them)."""
    xa, sa, ya = _boxes(xy_a, size_a, yaw_a)
    xb, sb, yb = _boxes(xy_b, size_b, yaw_b)
    ua, va = axes(ya)
    ub, vb = axes(yb)
    d = xb - xa
    hit = np.ones(len(xa), dtype=bool)
    for axis in (ua, va, ub, vb):
        reach_a = np.abs((ua * axis).sum(-1)) * sa[:, 0] / 2.0 + np.abs((va * axis).sum(-1)) * sa[:, 1] / 2.0
        reach_b = np.abs((ub * axis).sum(-1)) * sb[:, 0] / 2.0 + np.abs((vb * axis).sum(-1)) * sb[:, 1] / 2.0
        hit &= reach_a + reach_b - np.abs((d * axis).sum(-1)) > eps
    return hit


def aligned_overlap_area(xy_a: np.ndarray, size_a: np.ndarray, xy_b: np.ndarray, size_b: np.ndarray) -> np.ndarray:
    """Returns the area shared by each pair of upright boxes (a[i], b[i]), (N, 2) arrays each: the
    axis-aligned formula, with scene.overlap_area's arithmetic (the same numbers to the bit)."""
    a0, a1 = xy_a - size_a / 2.0, xy_a + size_a / 2.0
    b0, b1 = xy_b - size_b / 2.0, xy_b + size_b / 2.0
    w = np.minimum(a1[:, 0], b1[:, 0]) - np.maximum(a0[:, 0], b0[:, 0])
    h = np.minimum(a1[:, 1], b1[:, 1]) - np.maximum(a0[:, 1], b0[:, 1])
    return np.maximum(w, 0.0) * np.maximum(h, 0.0)


def overlap_area(xy_a, size_a, yaw_a, xy_b, size_b, yaw_b) -> np.ndarray:
    """Returns the exact area (m^2) shared by each pair of boxes (a[i], b[i]).

    Pairs where both footprints are upright (yaw 0 or a half turn) take the axis-aligned formula
    (the points-only contract's numbers, to the bit); the others shapely's polygon intersection."""
    xa, sa, ya = _boxes(xy_a, size_a, yaw_a)
    xb, sb, yb = _boxes(xy_b, size_b, yaw_b)
    if not (ya.any() or yb.any()):
        return aligned_overlap_area(xa, sa, xb, sb)  # every box upright: no yaw to fold
    ya, yb = _footprint(ya), _footprint(yb)
    out = np.zeros(len(xa))
    aligned = (ya == 0.0) & (yb == 0.0)
    if aligned.any():
        out[aligned] = aligned_overlap_area(xa[aligned], sa[aligned], xb[aligned], sb[aligned])
    rest = ~aligned
    if rest.any():
        import shapely

        ca = shapely.polygons(corners(xa[rest], sa[rest], ya[rest]))
        cb = shapely.polygons(corners(xb[rest], sb[rest], yb[rest]))
        out[rest] = shapely.area(shapely.intersection(ca, cb))
    return out


# ----------------------------------------------------------------------------- torch

_MAX_VERTICES = 8  # a rectangle clipped by a rectangle has at most 8 vertices


def corners_torch(xy, size, yaw):
    """Returns the (..., 4, 2) corners of boxes (..., 2), (..., 2), (...) in torch, counter-clockwise."""
    import torch

    c, s = torch.cos(yaw), torch.sin(yaw)
    u = torch.stack([c, s], dim=-1)
    v = torch.stack([-s, c], dim=-1)
    signs = torch.tensor([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]], dtype=xy.dtype, device=xy.device)
    hw = (size[..., :1] / 2.0 * u).unsqueeze(-2)
    hh = (size[..., 1:] / 2.0 * v).unsqueeze(-2)
    return xy.unsqueeze(-2) + signs[:, :1] * hw + signs[:, 1:] * hh


def overlap_area_torch(xy_a, size_a, yaw_a, xy_b, size_b, yaw_b):
    """Returns the exact overlap area of each pair of boxes (batch shapes broadcast), in torch,
    differentiable in the centres, sizes and yaws wherever the area is (not at the instants a
    vertex of one box crosses an edge of the other).

    The polygon of box a is clipped by the four edge half-planes of box b (Sutherland-Hodgman,
    on a fixed budget of 8 vertices with a validity mask, so a batch is a few tensor ops per
    edge), and its area is the shoelace sum."""
    import torch

    pa = corners_torch(xy_a, size_a, yaw_a)
    pb = corners_torch(xy_b, size_b, yaw_b)
    pa, pb = torch.broadcast_tensors(pa, pb)
    batch = pa.shape[:-2]
    poly = torch.cat([pa, pa[..., :1, :].expand(*batch, _MAX_VERTICES - 4, 2)], dim=-2)
    valid = torch.zeros(*batch, _MAX_VERTICES, dtype=torch.bool, device=pa.device)
    valid[..., :4] = True
    for k in range(4):
        e0, e1 = pb[..., k, :], pb[..., (k + 1) % 4, :]
        edge = e1 - e0
        # Signed distance (times |edge|) of each vertex to the edge's line; inside is >= 0 (CCW).
        side = edge[..., None, 0] * (poly[..., 1] - e0[..., None, 1]) - edge[..., None, 1] * (poly[..., 0] - e0[..., None, 0])
        poly, valid = _clip(poly, valid, side)
    nxt = torch.roll(poly, -1, dims=-2)
    cross = poly[..., 0] * nxt[..., 1] - poly[..., 1] * nxt[..., 0]
    return (0.5 * cross.sum(-1)).clamp(min=0.0)


def _clip(poly, valid, side):
    """One Sutherland-Hodgman step: the vertices of `poly` (valid ones first, the rest copies of
    the first) kept or cut by the half-plane side >= 0, compacted back into the fixed budget."""
    import torch

    n = poly.shape[-2]
    # The ring of valid vertices: vertex i's successor is i + 1, or vertex 0 after the last valid one.
    count = valid.sum(-1, keepdim=True)
    idx = torch.arange(n, device=poly.device)
    succ = torch.where(idx + 1 < count, idx + 1, torch.zeros_like(idx))
    nxt = torch.gather(poly, -2, succ.unsqueeze(-1).expand_as(poly))
    s0 = side
    s1 = torch.gather(side, -1, succ)
    inside0 = s0 >= 0
    inside1 = s1 >= 0
    denom = s0 - s1
    t = s0 / torch.where(denom.abs() > 0, denom, torch.ones_like(denom))
    cut = poly + t.unsqueeze(-1) * (nxt - poly)
    # Each edge (i -> succ i) emits up to two points: vertex i if inside, the crossing if it crosses.
    keep_vertex = valid & inside0
    keep_cut = valid & (inside0 != inside1)
    points = torch.stack([poly, cut], dim=-2).flatten(-3, -2)  # (..., 2n, 2): v0, c0, v1, c1, ...
    mask = torch.stack([keep_vertex, keep_cut], dim=-1).flatten(-2)
    # Compact: the kept points first, in ring order (a stable sort of "not kept").
    order = torch.sort((~mask).to(torch.int8), dim=-1, stable=True).indices[..., :n]
    points = torch.gather(points, -2, order.unsqueeze(-1).expand(*order.shape, 2))
    kept = torch.gather(mask, -1, order)
    first = points[..., :1, :].expand_as(points)
    points = torch.where(kept.unsqueeze(-1), points, first)
    return points, kept


def min_area_rect(points) -> tuple[np.ndarray, np.ndarray, float]:
    """Returns (centre, extents, angle) of the smallest rectangle around 2-D points: its first
    extent along the direction `angle` (radians, in (-pi/4, pi/4]), the second across it.

    The rectangle has a side on an edge of the points' convex hull (Freeman and Shapira 1975),
    so the hull's edge directions are the candidates (rotating calipers, all at once). Among
    rectangles of equal area (a square's four sides), the angle nearest 0 wins: points on a
    pixel grid that fill an upright box give that box."""
    from scipy.spatial import ConvexHull, QhullError

    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    try:
        hull = pts[ConvexHull(pts).vertices]
    except (QhullError, ValueError):  # fewer than 3 distinct points, or all on one line
        hull = np.unique(pts, axis=0)
    edges = np.roll(hull, -1, axis=0) - hull
    angles = np.arctan2(edges[:, 1], edges[:, 0]) if len(hull) > 1 else np.zeros(1)
    angles = (angles + np.pi / 4) % (np.pi / 2) - np.pi / 4  # a rectangle repeats every quarter turn
    angles = np.unique(np.concatenate([[0.0], angles]))
    c, s = np.cos(angles), np.sin(angles)
    along = hull @ np.stack([c, s])  # (points, angles)
    across = hull @ np.stack([-s, c])
    ext_a = along.max(axis=0) - along.min(axis=0)
    ext_b = across.max(axis=0) - across.min(axis=0)
    area = ext_a * ext_b
    best = np.flatnonzero(area <= area.min() * (1 + 1e-9))
    k = best[np.argmin(np.abs(angles[best]))]
    mid_a = (along[:, k].max() + along[:, k].min()) / 2.0
    mid_b = (across[:, k].max() + across[:, k].min()) / 2.0
    centre = mid_a * np.array([c[k], s[k]]) + mid_b * np.array([-s[k], c[k]])
    angle = float(angles[k])
    if angle <= -np.pi / 4:  # the range's open end
        angle += np.pi / 2
    return centre, np.array([ext_a[k], ext_b[k]]), angle
