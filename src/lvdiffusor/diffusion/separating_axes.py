"""Penetration of oriented boxes by separating axes: the push with which collision guidance parts
turned boxes (orientation part 2).

Two boxes overlap exactly when their projections overlap on each of the four axes of their edges
(the separating-axis theorem, as lvdiffusor.geometry.overlaps tests it in numpy). On axis a the
penetration is

    pen_a = r_i(a) + r_j(a) + clearance - |(p_i - p_j) . a|,   r_k(a) = w_k/2 |u_k . a| + h_k/2 |v_k . a|,

with u_k the box's width axis (cos yaw_k, sin yaw_k) and v_k its height axis. The pair's depth is
the least penetration over the four axes when all four are positive (0 otherwise), and the axis
of least penetration, pointed from j to i, is the way to part them: each box moving half the
depth along it, apart, separates an isolated pair exactly on that axis. At yaw 0 the four axes
are x, y, x, y, and the depth and the push are CollisionGuidance's axis-aligned ones, to rounding
(tests/test_separating_axes.py), with the tie at equal penetrations going to x as there.

The workspace term is the same on turned boxes: a box must keep its footprint (the axis-aligned
box around it as turned, lvdiffusor.geometry.aabb_half_extents) inside the workspace, and
inside_push brings back the centre of one that reaches past an edge.

Within one guidance projection the yaws stay as the denoised estimate holds them and only the
centres move, so what a pair owes to the yaws (its four axes and reaches) is measured once per
projection, each pair i < j once, its push given to both boxes opposite ways: in torch as lists
(PairList, TurnedPairs: the pairs near enough to overlap, for a large batch), and in numpy as
matrix products (DensePairs, for a small batch such as one goal, where the count of operations, not
their size, is the time). `penetration` is the dense reference both are tested against.

Positions and sizes are in metres, as inside the guidance's penalty.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from lvdiffusor.diffusion.pose import wrap


def _frame(ci, si, cj, sj, wi, hi, wj, hj, clearance: float):
    """Returns (reach, ax, ay), each (..., 4), of pairs given as tensors of one shape (or
    broadcasting to it): on each of the pair's four axes (i's width, i's height, j's width, j's
    height) the two boxes' reaches plus the clearance, and the axis (x, y). They come of the yaws
    and sizes alone: both yaws' cosines and sines, both half sizes."""
    cos_d = (ci * cj + si * sj).abs()  # |cos(yaw_j - yaw_i)|
    sin_d = (si * cj - ci * sj).abs()
    reach = torch.stack(torch.broadcast_tensors(
        wi + (wj * cos_d + hj * sin_d),  # i's width axis
        hi + (wj * sin_d + hj * cos_d),  # i's height axis
        wj + (wi * cos_d + hi * sin_d),  # j's width axis
        hj + (wi * sin_d + hi * cos_d),  # j's height axis
    ), dim=-1) + clearance
    pair = reach[..., 0]
    ax = torch.stack(torch.broadcast_tensors(ci, -si, cj, -sj, pair), dim=-1)[..., :4]
    ay = torch.stack(torch.broadcast_tensors(si, ci, sj, cj, pair), dim=-1)[..., :4]
    return reach, ax, ay


def _least_along(dx, dy, reach, ax, ay, tie):
    """Returns the least penetration over the pair's four axes (positive: they overlap) and that
    axis pointed from j to i, (x, y), of the offsets from j to i and the pairs' _frame; `tie` is
    the sign of a tie (coincident centres)."""
    along = dx[..., None] * ax + dy[..., None] * ay  # the offset on each axis
    least, k = (reach - along.abs()).min(dim=-1)  # the first least on a tie: x before y at yaw 0
    pick = k[..., None]
    side = along.gather(-1, pick).squeeze(-1)
    sign = torch.where(side > 0, 1.0, torch.where(side < 0, -1.0, tie.expand(least.shape)))
    return least, ax.gather(-1, pick).squeeze(-1) * sign, ay.gather(-1, pick).squeeze(-1) * sign


def _least(dx, dy, ci, si, cj, sj, wi, hi, wj, hj, clearance: float, tie):
    """Returns _least_along's least penetration and axis of pairs given by their offsets, yaws'
    cosines and sines and half sizes (_frame's)."""
    return _least_along(dx, dy, *_frame(ci, si, cj, sj, wi, hi, wj, hj, clearance), tie)


def _parts(p: torch.Tensor, yaw: torch.Tensor, sizes: torch.Tensor):
    return p[..., 0], p[..., 1], torch.cos(yaw), torch.sin(yaw), sizes[..., 0] / 2.0, sizes[..., 1] / 2.0


def penetration(p: torch.Tensor, yaw: torch.Tensor, sizes: torch.Tensor, clearance: float
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """Returns the (B, N, N) depth of each pair (i, j) of boxes (0 where apart on some axis, and
    on the diagonal) and the (B, N, N, 2) unit axis of least penetration, pointed from j to i
    (ties of coincident centres broken by index, i > j pointing up the axis).

    p (B, N, 2) centres, yaw (B, N), sizes (B, N, 2) width and height, all in metres.

    Every reach comes from the pair's relative turn: on i's width axis, i reaches w_i / 2 and j
    reaches w_j / 2 |cos(yaw_j - yaw_i)| + h_j / 2 |sin(yaw_j - yaw_i)|, and so on for the other
    three axes, so the work is a few products per pair, not a projection of every corner.
    """
    n = p.shape[1]
    x, y, c, s, hw, hh = _parts(p, yaw, sizes)
    row, col = (lambda t: t[:, :, None]), (lambda t: t[:, None, :])
    idx = torch.arange(n, device=p.device)
    tie = torch.where(idx[:, None] > idx[None, :], 1.0, -1.0).to(p.dtype)
    least, ax, ay = _least(row(x) - col(x), row(y) - col(y), row(c), row(s), col(c), col(s),
                           row(hw), row(hh), col(hw), col(hh), clearance, tie)
    eye = torch.eye(n, dtype=torch.bool, device=p.device)
    depth = torch.where((least > 0) & ~eye, least, torch.zeros_like(least))
    return depth, torch.stack([ax, ay], dim=-1)


PREFILTER_SLACK = 1e-6  # metres: a pair further apart than its bound (PairList.turned) by this cannot overlap
DENSE_PAIRS = 2048  # a guidance projection of at most this many (i, j) pairs runs in numpy (DensePairs)


def pair_push(p: torch.Tensor, yaw: torch.Tensor, sizes: torch.Tensor, pair_ok: torch.Tensor,
              clearance: float) -> torch.Tensor:
    """Returns the (B, N, 2) push that parts the overlapping pairs that may not overlap (`pair_ok`
    (B, N, N), symmetric): each box of a pair moves half the pair's depth along its axis of least
    penetration, away from the other, summed over its pairs (metres).

    It is PairList's push: each pair (i < j) measured once, only where its offset lies within the
    bound of PairList.turned, and its push given to both boxes, opposite ways. That is the sum of
    penetration's half depths along their axes over the ordered pairs (tests/test_separating_axes.py).
    `pair_ok` is read above its diagonal: CollisionGuidance's is symmetric by construction, and an
    asymmetric one is refused."""
    if not torch.equal(pair_ok, pair_ok.transpose(1, 2)):
        raise ValueError("pair_push: pair_ok must be symmetric (a pair may overlap both ways or neither)")
    return PairList.of(pair_ok).turned(yaw, sizes, clearance).push(p)


@dataclass(frozen=True)
class PairList:
    """The pairs of a batch that may not overlap, each once (i < j): scene b, boxes i and j."""

    b: torch.Tensor
    i: torch.Tensor
    j: torch.Tensor

    @classmethod
    def of(cls, pair_ok: torch.Tensor) -> PairList:
        """`pair_ok` (B, N, N), symmetric: the pairs that may not overlap."""
        return cls(*torch.nonzero(torch.triu(pair_ok, diagonal=1), as_tuple=True))

    def turned(self, yaw: torch.Tensor, sizes: torch.Tensor, clearance: float) -> TurnedPairs:
        """Returns the pairs measured at yaws (B, N) and sizes (B, N, 2) metres, which a guidance
        projection holds while the centres move: each pair's four axes and reaches (_frame), and the
        bound per axis on the offset of a pair that overlaps, the clearance included (the prefilter)."""
        b, i, j = self.b, self.i, self.j
        c, s = torch.cos(yaw), torch.sin(yaw)
        hw, hh = sizes[..., 0] / 2.0, sizes[..., 1] / 2.0
        ci, si, cj, sj = c[b, i], s[b, i], c[b, j], s[b, j]
        reach, ax, ay = _frame(ci, si, cj, sj, hw[b, i], hh[b, i], hw[b, j], hh[b, j], clearance)
        # The offsets at which the pair's penetration is positive on i's two axes fill a rectangle
        # turned as i, of half extents reach[0] and reach[1] (the clearance in them), and likewise on
        # j's: the offset lies inside both, so its x is under the smaller of their half widths along
        # x, and its y likewise. (The footprints plus the clearance are not a bound: a turned pair
        # penetrates within the clearance up to sqrt(2) clearance past them.)
        aci, asi, acj, asj = ci.abs(), si.abs(), cj.abs(), sj.abs()
        near_x = torch.minimum(reach[:, 0] * aci + reach[:, 1] * asi, reach[:, 2] * acj + reach[:, 3] * asj)
        near_y = torch.minimum(reach[:, 0] * asi + reach[:, 1] * aci, reach[:, 2] * asj + reach[:, 3] * acj)
        near = torch.stack([near_x, near_y], dim=1) + PREFILTER_SLACK
        n = yaw.shape[1]
        return TurnedPairs(b * n + i, b * n + j, torch.cat([reach, ax, ay, near], dim=1), n)


@dataclass(frozen=True)
class TurnedPairs:
    """PairList's pairs at fixed yaws: `fi`, `fj` (P,) each pair's boxes as rows of the batch's
    (B * N) boxes (scene b's box i is b * n + i); `data` (P, 14) its reaches, axes' x and axes' y on
    its four axes (_frame's reach, ax, ay) and the prefilter's bound on the offset (x, y; metres:
    further apart on either, the pair cannot overlap); `n` boxes a scene. Each row goes together,
    so that a subset of the pairs is three gathers."""

    fi: torch.Tensor
    fj: torch.Tensor
    data: torch.Tensor
    n: int

    def push(self, p: torch.Tensor) -> torch.Tensor:
        """Returns pair_push's (B, N, 2) push at centres p (B, N, 2), metres: the pairs within the
        prefilter's bound are measured, each box moving half the depth along the axis of least
        penetration, i away from j and j away from i (coincident centres: i down the axis)."""
        flat = p.reshape(-1, 2)
        fi, fj = self.fi, self.fj
        d = flat.index_select(0, fi) - flat.index_select(0, fj)  # (P, 2): from j to i
        k = torch.nonzero(((self.data[:, 12:] - d.abs()) > 0).all(dim=1), as_tuple=True)[0]
        out = torch.zeros_like(flat)
        if k.numel() == 0:
            return out.view_as(p)
        d, data = d[k], self.data[k]
        least, ux, uy = _least_along(d[:, 0], d[:, 1], data[:, :4], data[:, 4:8], data[:, 8:12], d.new_tensor(_DOWN))
        half_depth = least.clamp(min=0.0) / 2.0
        v = torch.stack([half_depth * ux, half_depth * uy], dim=-1)
        out.index_add_(0, fi[k], v)
        return out.index_add_(0, fj[k], -v).view_as(p)

    def of_scenes(self, keep: torch.Tensor) -> TurnedPairs:
        """Returns the pairs of the scenes where `keep` (B,) is true, renumbered as keep's rows."""
        b = self.fi // self.n
        k = torch.nonzero(keep[b], as_tuple=True)[0]
        shift = (b[k] - (torch.cumsum(keep, 0) - 1)[b[k]]) * self.n  # each kept scene moves up to its new row
        return TurnedPairs(self.fi[k] - shift, self.fj[k] - shift, self.data[k], self.n)


_DOWN = -1.0  # the tie of a pair i < j: coincident centres part with i down the axis


def footprint_half(sizes: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """Returns the (..., 2) half extents of the axis-aligned box around each turned box: sizes / 2
    exactly at yaw 0 and at a half turn (a rectangle is the same one turned end for end)."""
    folded = wrap(2.0 * yaw) / 2.0  # the yaw modulo a half turn, in [-pi/2, pi/2)
    c, s = torch.cos(folded).abs(), torch.sin(folded).abs()
    w, h = sizes[..., 0], sizes[..., 1]
    return torch.stack([c * w + s * h, s * w + c * h], dim=-1) / 2.0


def inside_push(p: torch.Tensor, yaw: torch.Tensor, sizes: torch.Tensor, half_extent: torch.Tensor,
                inset: float) -> torch.Tensor:
    """Returns the (B, N, 2) push that brings each box's footprint inside the workspace of
    `half_extent` (2,) less `inset`, per axis (0 for a box inside), in metres."""
    return reach_push(p, half_extent - footprint_half(sizes, yaw) - inset)


def reach_push(p: torch.Tensor, reach: torch.Tensor) -> torch.Tensor:
    """Returns the push that brings each centre p (B, N, 2) within `reach` (B, N, 2) of the origin,
    per axis: inside_push's, of the reaches a guidance projection holds."""
    return p.clamp(-reach, reach) - p


class DensePairs:
    """Every pair (i < j) of a small batch of turned boxes whose yaws and sizes stay fixed while their
    centres move, as they do through one guidance projection, in numpy (float64). A batch this
    small (one goal: 8 boxes, 28 pairs) is a few dozen tiny arrays per step, where a numpy operation
    costs about a microsecond and a torch one several, so the work is laid out for few operations:
    each pair's four axes, as rows of a matrix over the scene's centres (+ the axis at i's, - at
    j's), give the offsets' projections in one product, and the same rows, picked at each pair's
    axis of least penetration and weighted by its half depth, give the push in another. It is
    pair_push's push, to rounding (tests/test_separating_axes.py).

    yaw (B, N) and sizes (B, N, 2) metres are numpy arrays; `pairs` is PairConstants.of(pair_ok)."""

    def __init__(self, yaw: np.ndarray, sizes: np.ndarray, clearance: float, pairs: PairConstants):
        self.pairs = pairs
        b, n = yaw.shape
        p = pairs.sign.shape[0]
        box = np.empty((5, b, n))  # each box's cos, sin, -sin, half width, half height
        np.cos(yaw, out=box[0])
        np.sin(yaw, out=box[1])
        np.negative(box[1], out=box[2])
        np.multiply(sizes[..., 0], 0.5, out=box[3])
        np.multiply(sizes[..., 1], 0.5, out=box[4])
        ends = box[:, :, pairs.ends]  # (5, B, 2, P): the pairs' i, then j
        (ci, cj), (si, sj) = ends[0].swapaxes(0, 1), ends[1].swapaxes(0, 1)
        turn = np.stack([np.abs(ci * cj + si * sj), np.abs(si * cj - ci * sj)], axis=1)  # |cos|, |sin| of yaw_j - yaw_i
        own = ends[3:].transpose(1, 2, 0, 3).reshape(b, 4, p)  # w_i, h_i, w_j, h_j: each axis's own box
        # On i's width axis i reaches w_i and j reaches w_j |cos| + h_j |sin|, and so on (_frame).
        self.reach = own + (own[:, _OTHER_W] * turn[:, _COS_W] + own[:, _OTHER_H] * turn[:, _SIN_W]) + clearance
        ax = ends[_AX_PART, :, _AX_END].swapaxes(0, 1)  # (B, 4, P): cos_i, -sin_i, cos_j, -sin_j
        ay = ends[_AY_PART, :, _AX_END].swapaxes(0, 1)  # sin_i, cos_i, sin_j, cos_j
        rows = np.empty((b, 4, p, n, 2))
        np.multiply(ax[..., None], pairs.sign, out=rows[..., 0])
        np.multiply(ay[..., None], pairs.sign, out=rows[..., 1])
        self.rows = rows.reshape(b, 4 * p, 2 * n)

    def push(self, p: np.ndarray) -> np.ndarray:
        """Returns pair_push's (B, N, 2) push at centres p (B, N, 2), metres."""
        b = p.shape[0]
        along = (self.rows @ p.reshape(b, -1, 1)).reshape(self.reach.shape)  # the offset from j to i on each axis
        pen = self.reach - np.abs(along)
        # The first least (x before y at yaw 0, as torch's min), as an index into the flat arrays.
        k = pen.argmin(axis=1) * pen.shape[2] + self.pairs.first
        half = np.maximum(pen.take(k), 0.0) * np.where(along.take(k) > 0.0, self.pairs.live, self.pairs.down)
        picked = self.rows.reshape(-1, self.rows.shape[-1]).take(k, axis=0)  # (B, P, 2N)
        return (half[:, None, :] @ picked).reshape(p.shape)


# DensePairs' four axes of a pair (i's width, i's height, j's width, j's height): which box's size
# is the other's on each (w_j, w_j, w_i, w_i and h_j, h_j, h_i, h_i of own's w_i, h_i, w_j, h_j), which
# of |cos| and |sin| of the turn multiplies the other's width, and where each axis's x and y come from
# (ends' cos, sin, -sin rows at the pair's i or j).
_OTHER_W, _OTHER_H = [2, 2, 0, 0], [3, 3, 1, 1]
_COS_W, _SIN_W = [0, 1, 0, 1], [1, 0, 1, 0]
_AX_PART, _AY_PART, _AX_END = np.array([0, 2, 0, 2]), np.array([1, 0, 1, 0]), np.array([0, 0, 1, 1])


@dataclass(frozen=True)
class PairConstants:
    """What DensePairs needs of a batch's pairs that no yaw changes: the pairs i < j of a scene of N
    (`ends` (2, P), the upper triangle's i and j, and `sign` (P, N), +1 at i and -1 at j), `live`
    (B, P) half of whether the pair may not overlap (each box moves half the depth; 0: it may), and
    `first` (B, P) where each pair's first axis lies in the flat (B, 4, P) arrays."""

    ends: np.ndarray
    sign: np.ndarray
    live: np.ndarray
    first: np.ndarray
    down: np.ndarray  # -live: the half depth's sign where the offset points down the axis (or is 0)

    @classmethod
    def of(cls, pair_ok: np.ndarray) -> PairConstants:
        """`pair_ok` (B, N, N), symmetric: the pairs that may not overlap."""
        b, n = pair_ok.shape[:2]
        i, j = np.triu_indices(n, 1)
        p = i.size
        sign = np.zeros((p, n))
        sign[np.arange(p), i] = 1.0
        sign[np.arange(p), j] = -1.0
        first = np.arange(b)[:, None] * 4 * p + np.arange(p)
        live = pair_ok[:, i, j] * 0.5
        return cls(np.stack([i, j]), sign, live, first, -live)


def _numpy(t) -> np.ndarray:
    """Returns a tensor as a numpy array (float64 where it is floating), an array as it is."""
    if isinstance(t, torch.Tensor):
        t = t.detach().cpu()
        return (t.double() if t.is_floating_point() else t).numpy()
    return np.asarray(t)
