"""Penetration of oriented boxes by separating axes, in torch: the push that guidance will make on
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


PREFILTER_SLACK = 1e-6  # metres: a pair whose footprints are further apart than this cannot overlap
DENSE_PAIRS = 2048  # pair_push measures a batch of at most this many (i, j) pairs whole


def pair_push(p: torch.Tensor, yaw: torch.Tensor, sizes: torch.Tensor, pair_ok: torch.Tensor,
              clearance: float) -> torch.Tensor:
    """Returns the (B, N, 2) push that parts the overlapping pairs that may not overlap (`pair_ok`
    (B, N, N)): each box of a pair moves half the pair's depth along its axis of least
    penetration, away from the other, summed over its pairs (metres).

    In a batch of more than DENSE_PAIRS pairs, only the pairs whose footprints (footprint_half)
    overlap are measured, as a list: a pair apart by its footprints is apart, and late in sampling
    most pairs are. A small batch (one goal) is measured whole, in fewer and larger operations,
    which is what its time is made of. Either way the push is penetration's, summed
    (tests/test_separating_axes.py)."""
    if p.shape[0] * p.shape[1] ** 2 <= DENSE_PAIRS:
        depth, axis = penetration(p, yaw, sizes, clearance)
        return ((depth * pair_ok)[..., None] * axis / 2.0).sum(dim=2)
    fh = footprint_half(sizes, yaw)
    gap = (fh[:, :, None, :] + fh[:, None, :, :] + clearance + PREFILTER_SLACK
           - (p[:, :, None, :] - p[:, None, :, :]).abs())
    eye = torch.eye(p.shape[1], dtype=torch.bool, device=p.device)
    b, i, j = torch.nonzero((gap > 0).all(dim=-1) & pair_ok & ~eye, as_tuple=True)
    out = torch.zeros_like(p)
    if b.numel() == 0:
        return out
    x, y, c, s, hw, hh = _parts(p, yaw, sizes)
    tie = torch.where(i > j, 1.0, -1.0).to(p.dtype)
    least, ax, ay = _least(x[b, i] - x[b, j], y[b, i] - y[b, j], c[b, i], s[b, i], c[b, j], s[b, j],
                           hw[b, i], hh[b, i], hw[b, j], hh[b, j], clearance, tie)
    half_depth = least.clamp(min=0.0) / 2.0
    return out.index_put_((b, i), torch.stack([half_depth * ax, half_depth * ay], dim=-1), accumulate=True)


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
    reach = half_extent - footprint_half(sizes, yaw) - inset
    return torch.relu(-reach - p) - torch.relu(p - reach)


class DensePairs:
    """Every pair of a small batch of turned boxes whose yaws and sizes stay fixed while their
    centres move, as they do through one guidance projection, in numpy (float64): what the pairs'
    depths take from the yaws alone (each pair's four axes and four reaches) is computed once, and
    push(p) costs the offsets' projections onto those axes and a least per pair. A batch this small
    (one goal: 8 boxes, 64 pairs) is made of a few dozen tiny arrays per step, where a numpy
    operation costs about a microsecond and a torch one several, so every step is a few matrix
    products rather than a formula per axis. It is pair_push's dense push, to rounding
    (tests/test_separating_axes.py).

    yaw (B, N), sizes (B, N, 2) metres and pair_ok (B, N, N) are numpy arrays (or tensors);
    `pairs` (PairConstants.of(pair_ok)) may be given when the same batch is measured again."""

    def __init__(self, yaw, sizes, pair_ok, clearance: float, pairs: PairConstants | None = None):
        yaw, sizes = _numpy(yaw), _numpy(sizes)
        self.pairs = pairs or PairConstants.of(_numpy(pair_ok))
        b, n = yaw.shape
        c, s = np.cos(yaw), np.sin(yaw)
        frame = np.stack([c, s, -s, c], axis=-1).reshape(b, n, 2, 2)  # each box's width and height axes, as rows
        fi = np.broadcast_to(frame[:, :, None], (b, n, n, 2, 2))
        fj = np.broadcast_to(frame[:, None, :], (b, n, n, 2, 2))
        self.axes = axes = np.concatenate([fi, fj], axis=-2)  # (B, N, N, 4, 2): i's two axes, then j's
        half = sizes / 2.0
        turn = axes.swapaxes(-1, -2)
        # A box reaches w/2 |u . a| + h/2 |v . a| along axis a: both boxes' reaches on each axis.
        self.reach = (np.einsum("bnk,bnmka->bnma", half, np.abs(fi @ turn))
                      + np.einsum("bmk,bnmka->bnma", half, np.abs(fj @ turn)) + clearance)
        self._flat_axes = axes.reshape(-1, 2)

    def of_scenes(self, keep) -> DensePairs:
        """Returns the pairs of the scenes where `keep` (B,) is true."""
        keep = np.asarray(keep)
        out = DensePairs.__new__(DensePairs)
        out.axes, out.reach = self.axes[keep], self.reach[keep]
        out._flat_axes = out.axes.reshape(-1, 2)
        out.pairs = self.pairs.of_scenes(keep)
        return out

    def push(self, p: np.ndarray) -> np.ndarray:
        """Returns pair_push's (B, N, 2) push at centres p (B, N, 2), metres, as numpy arrays."""
        d = p[:, :, None, :] - p[:, None, :, :]  # (B, N, N, 2): from j to i
        along = (self.axes @ d[..., None])[..., 0]  # the offset on each of the four axes
        pen = self.reach - np.abs(along)
        # The first least on a tie (x before y at yaw 0, as torch's min), read from the flat arrays.
        k = self.pairs.flat + pen.argmin(axis=-1).ravel()
        side = along.take(k)
        sign = np.where(side == 0.0, self.pairs.tie, np.sign(side))
        half = np.maximum(pen.take(k), 0.0) * self.pairs.live * sign
        return (half[:, None] * self._flat_axes.take(k, axis=0)).reshape(d.shape).sum(axis=2)


@dataclass(frozen=True)
class PairConstants:
    """What DensePairs needs of a batch's pairs that no yaw changes, flat over (B, N, N): `live`
    half of whether the pair may not overlap (each box moves half the depth), `tie` the sign that
    parts coincident centres (i > j up the axis), `flat` where each pair's four axes start."""

    live: np.ndarray
    tie: np.ndarray
    flat: np.ndarray

    @classmethod
    def of(cls, pair_ok: np.ndarray) -> PairConstants:
        b, n = pair_ok.shape[:2]
        idx = np.arange(n)
        tie = np.broadcast_to(np.where(idx[:, None] > idx[None, :], 1.0, -1.0), (b, n, n)).ravel()
        live = ((pair_ok & ~np.eye(n, dtype=bool)) * 0.5).ravel()
        return cls(live, tie, np.arange(b * n * n) * 4)

    def of_scenes(self, keep: np.ndarray) -> PairConstants:
        b = keep.shape[0]
        live, tie = (t.reshape(b, -1)[keep].ravel() for t in (self.live, self.tie))
        return PairConstants(live, tie, np.arange(live.size) * 4)


def _numpy(t) -> np.ndarray:
    """Returns a tensor as a numpy array (float64 where it is floating), an array as it is."""
    if isinstance(t, torch.Tensor):
        t = t.detach().cpu()
        return (t.double() if t.is_floating_point() else t).numpy()
    return np.asarray(t)
