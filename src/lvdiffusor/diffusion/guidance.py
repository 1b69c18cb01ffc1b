"""Collision-aware sampling: guidance of the probability-flow ODE towards goals a robot can place.

A goal can be executed only if no two boxes overlap (stacking pairs, a cup on its saucer, are
meant to) and every box lies inside the workspace. Guidance puts that into the sampler, as
physics-guided scene diffusion does (PhyScene, Yang et al., CVPR 2024): there the gradient of a
box-collision loss of the *predicted* layout is added to the reverse step, and only on the last,
low-noise part of the schedule, where the predicted boxes are sharp enough for a collision to
mean something.

Here the predicted layout is the denoised estimate of the VE SDE (Tweedie's formula),

    D(x, sigma) = x + sigma^2 s(x, sigma),

and guidance moves it down the gradient of a differentiable penalty, a few steps per evaluation,

    P(p) = sum over non-stacked pairs i < j of depth_ij(p)^2 + 2 sum over objects of out_i(p)^2,

with depth_ij the penetration of boxes i and j along the axis where it is smallest (their
overlap plus `clearance`; 0 when apart) and out_i how far box i reaches past the workspace edge
(plus `inset`), per axis. With `support`, a stacking pair is exempt only as a support: an object
whose box overlaps one of its supports (a cup touching a saucer) must stand on it, so

    + sum over such pairs of over_ij(p)^2,

with over_ij how far the object's centre lies past the support's edge less `clearance` (per
axis; the nearest overlapping support when there are several). A cup half on the saucer's rim
would tip over; a cup beside its saucer, not touching it, is left alone.

A step of 1/4 of the gradient separates an isolated pair exactly (each box moves half the
depth) and brings a box back inside: `weight` scales that step. The weight ramps from 0 at
`sigma_start` to `weight` at `sigma_full` (linear in log sigma, so that RK45's step control sees
a continuous drift) and stays there to the end. The guided score is
(D~ - x) / sigma^2: every solver sees an ordinary score function, RK45 included, and the
network, the SDE and the solvers know nothing of guidance.

Positions are in metres inside the penalty (the model works in units of the workspace
half-extent), so `clearance` and `inset` are metres and a push is the same in x and y.

A model with an orientation (its state holds each object's yaw) is guided on turned boxes: the
depth of a pair is its least penetration over the four axes of its edges, and the push is along
that axis (lvdiffusor.diffusion.separating_axes), at the yaw the denoised estimate holds, which
the projection leaves as it is. A box's footprint at that yaw must lie inside the workspace. The
support term keeps the boxes as they lie unturned (a cup and its round saucer).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from lvdiffusor.diffusion import separating_axes
from lvdiffusor.diffusion.batching import PaddedScenes
from lvdiffusor.diffusion.pose import ORIENTATIONS, state_dims, yaw_of_state
from lvdiffusor.diffusion.repulsion import Repulsion
from lvdiffusor.diffusion.sampler_config import GuidanceConfig
from lvdiffusor.diffusion.samplers import ScoreFn
from lvdiffusor.diffusion.sde import VESDE
from lvdiffusor.geometry import aabb_half_extents


class CollisionGuidance:
    """The penalty's projection for one padded batch: which pairs may not overlap, and the box sizes."""

    def __init__(self, cfg: GuidanceConfig, batch: PaddedScenes, half_extent: Sequence[float],
                 stacked: torch.Tensor, supports: torch.Tensor | None = None):
        """`stacked` is a (C, C) bool matrix over category indices: pairs allowed to overlap;
        `supports` (C, C) says which category stands on which (support_matrix), used with `cfg.support`."""
        self.cfg = cfg
        dev = batch.x.device
        self.orders = batch.orders
        self._numpy = None  # _project_dense's numpy copies of the constants, made on first use
        self._pairs = None  # the torch loop's pairs that may not overlap (separating_axes.PairList), on first use
        # The yaw coordinates' reading, the orientation of the state's width (lvdiffusor.diffusion.pose):
        # None for a position-only state.
        self.orientation = next((o for o in ORIENTATIONS if o != "none" and state_dims(o) == batch.x.shape[-1]), None)
        self.half = torch.as_tensor(list(half_extent), dtype=batch.x.dtype, device=dev)
        self.sizes = batch.sizes * self.half  # metres
        mask = batch.mask
        n = mask.shape[1]
        cats = batch.categories
        allowed = stacked.to(dev)[cats[:, :, None], cats[:, None, :]]
        allowed = allowed | allowed.transpose(1, 2)
        eye = torch.eye(n, dtype=torch.bool, device=dev)
        self.pair_ok = mask[:, :, None] & mask[:, None, :] & ~allowed & ~eye
        # Ties (coincident centres) break by index, antisymmetrically: i > j pushes i up.
        idx = torch.arange(n, device=dev)
        self.tie = torch.where(idx[:, None] > idx[None, :], 1.0, -1.0).to(batch.x.dtype)
        self.mask = mask[..., None].to(batch.x.dtype)
        # Constant over the iterations: the centre distance below which a pair overlaps (per axis,
        # clearance included) and how far a centre may go before its box leaves the workspace.
        s = self.sizes
        touch = (s[:, :, None, :] + s[:, None, :, :]) / 2.0 + cfg.clearance
        self.touch = touch.movedim(-1, 0).contiguous()  # (2, B, N, N): x, then y
        self.reach = self.half - s / 2.0 - cfg.inset
        # Support: the (object, support) pairs of the batch, as a list (there are few: a cup and
        # its saucer in some scenes), so the term costs O(pairs), not O(N^2) per scene.
        self.supports = None
        if cfg.support and supports is not None:
            on = supports.to(dev)[cats[:, :, None], cats[:, None, :]] & mask[:, :, None] & mask[:, None, :] & ~eye
            if bool(on.any()):
                self.supports = _SupportPairs.of(on, self.touch, s, cfg.clearance)

    def weight(self, sigma: torch.Tensor | np.ndarray) -> torch.Tensor | np.ndarray:
        """Returns the guidance weight at each sample's noise level (a tensor, or a numpy array for
        dense_score): 0 above sigma_start."""
        c = self.cfg
        lo, hi = math.log(c.sigma_full), math.log(c.sigma_start)
        if hi == lo:
            ramp = (sigma <= c.sigma_start) * 1.0
        else:
            log = np.log if isinstance(sigma, np.ndarray) else torch.log
            ramp = ((hi - log(sigma)) / (hi - lo)).clip(0.0, 1.0)
        return c.weight * ramp

    def dense(self, x: torch.Tensor) -> bool:
        """Returns whether a batch of states x (B, N, D) of turned boxes is small enough for the
        projection in numpy (at most separating_axes.DENSE_PAIRS pairs)."""
        return self.orientation is not None and x.shape[0] * x.shape[1] ** 2 <= separating_axes.DENSE_PAIRS

    def dense_score(self, x: torch.Tensor, s: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
        """Returns guided_score's score for a dense batch (x, its score s, its noise levels sigma
        (B,)), with the arithmetic around the projection in numpy too: what guided_score does in
        torch, at a numpy operation's microsecond where a torch one costs several."""
        sig = sigma.detach().cpu().numpy()
        w = self.weight(sig)
        if not (w > 0).any():
            return s
        xn, sn = x.detach().cpu().numpy(), s.detach().cpu().numpy()
        var = (sig * sig)[:, None, None]
        x0 = self._project_dense(xn + var * sn, w).astype(xn.dtype)
        return torch.from_numpy((x0 - xn) / var).to(x.device)

    def project(self, x0: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
        """Returns the layouts x0 (normalised, (B, N, D)) after `iterations` steps down the penalty.

        A scene whose step is at most `tolerance` (metres) in every coordinate has settled: it keeps
        its layout, and so that step, for the iterations left, and leaves the computation, which
        then runs on the scenes still moving only. With tolerance 0 (settled: apart and inside) the
        result is the same, to the bit, as stepping every scene. The yaw coordinates of the state
        are left as they are.
        """
        if self.dense(x0):  # a small batch of turned boxes: in numpy (_project_dense)
            out = self._project_dense(separating_axes._numpy(x0), separating_axes._numpy(weight))
            return torch.from_numpy(out).to(device=x0.device, dtype=x0.dtype)
        p = x0[..., :2] * self.half
        rows = None  # the scenes still in the computation (None: all of them)
        q, w, touch, ok, reach, mask = p, weight[:, None, None], self.touch, self.pair_ok, self.reach, self.mask
        sup = self.supports
        turned = None
        if self.orientation is not None:
            # The boxes as the estimate turns them, fixed through the projection: each pair measured
            # once at their yaws (separating_axes.PairList) and how far each centre may go before its
            # footprint leaves the workspace.
            yaw = yaw_of_state(x0[..., 2:], self.orders, self.orientation)
            if self._pairs is None:
                self._pairs = separating_axes.PairList.of(self.pair_ok)
            inside = self.half - separating_axes.footprint_half(self.sizes, yaw) - self.cfg.inset
            turned = (self._pairs.turned(yaw, self.sizes, self.cfg.clearance), inside)
        for _ in range(self.cfg.iterations):
            if turned is None:
                push = self._push(q, touch, ok, reach, mask, sup)
            else:
                push = self._turned_push(q, *turned, mask, sup)
            step = w * push
            moving = step.abs().flatten(1).amax(dim=1) > self.cfg.tolerance
            if not bool(moving.all()):
                rows = torch.arange(p.shape[0], device=p.device) if rows is None else rows
                p[rows[~moving]] = q[~moving]
                rows, q, step, w, ok, reach, mask = (t[moving] for t in (rows, q, step, w, ok, reach, mask))
                touch = touch[:, moving]
                if turned is not None:
                    turned = (turned[0].of_scenes(moving), turned[1][moving])
                if sup is not None:
                    sup = sup.of_scenes(moving)
                if rows.numel() == 0:
                    break
            q = q + step
        if rows is None:
            p = q
        elif rows.numel():
            p[rows] = q
        if x0.shape[-1] == 2:
            return p / self.half
        return torch.cat([p / self.half, x0[..., 2:]], dim=-1)

    def _project_dense(self, x0: np.ndarray, weight: np.ndarray) -> np.ndarray:
        """Returns project's result for a small batch of turned boxes (one goal, a few), in numpy
        (float64), of x0 and weight as numpy arrays: the yaws read from the estimate as yaw_of_state
        reads them, the pairs measured once (separating_axes.DensePairs), then the same steps as the
        torch loop, to rounding (tests/test_guidance.py), at a numpy operation's microsecond each
        where a torch one costs several. All scenes step together until every one has settled: a
        settled scene keeps its layout, as in the torch loop. A padded slot may reach anywhere (its
        reach is infinite), so its push is 0 without a mask."""
        if self._numpy is None:  # the batch's constants, once
            sup = self.supports.as_numpy() if self.supports is not None and self.supports.b.numel() else None
            self._numpy = (separating_axes._numpy(self.half), separating_axes._numpy(self.sizes),
                           separating_axes.PairConstants.of(separating_axes._numpy(self.pair_ok)),
                           separating_axes._numpy(self.mask) > 0, separating_axes._numpy(self.orders), sup)
        half, sizes, pairs, real, k, sup = self._numpy
        x = np.array(x0, dtype=np.float64)
        if self.orientation == "embedded":
            k_yaw = np.arctan2(x[..., 3], x[..., 2])
        else:
            k_yaw = x[..., 2] * math.pi
        wrapped = (k_yaw + math.pi) % (2.0 * math.pi) - math.pi  # pose.wrap
        yaw = np.where(k > 0, wrapped / np.maximum(k, 1), 0.0)
        dense = separating_axes.DensePairs(yaw, sizes, self.cfg.clearance, pairs)
        footprint = aabb_half_extents(sizes.reshape(-1, 2), yaw.ravel()).reshape(sizes.shape)  # numpy's, as turned
        reach = np.where(real, half - footprint - self.cfg.inset, np.inf)
        low = -reach
        q = x[..., :2] * half
        w = np.asarray(weight, dtype=np.float64)[:, None, None]
        for _ in range(self.cfg.iterations):
            push = dense.push(q) + (np.clip(q, low, reach) - q)  # separating_axes.reach_push's
            if sup is not None:
                push = sup.pull(q, push) * real
            step = w * push
            moving = np.abs(step).max(axis=(1, 2)) > self.cfg.tolerance
            if not moving.all():
                if not moving.any():
                    break
                step = step * moving[:, None, None]  # a settled scene stays as it is, as in the torch loop
            q = q + step
        x[..., :2] = q / half
        return x

    def _turned_push(self, p: torch.Tensor, pairs: separating_axes.TurnedPairs, inside: torch.Tensor,
                     mask: torch.Tensor, supports: _SupportPairs | None = None) -> torch.Tensor:
        """Returns _push's step on turned boxes (`pairs` measured at their yaws, `inside` the reach
        of each centre, separating_axes.inside_push's): pairs parted along their axis of least
        penetration, footprints brought inside the workspace."""
        out = pairs.push(p) + separating_axes.reach_push(p, inside)
        if supports is not None and supports.b.numel():
            out = supports.pull(p, out)
        return out * mask

    def _push(self, p: torch.Tensor, touch: torch.Tensor, pair_ok: torch.Tensor, reach: torch.Tensor,
              mask: torch.Tensor, supports: _SupportPairs | None = None) -> torch.Tensor:
        """Returns -1/4 of the penalty's gradient at p (metres): the step at weight 1.

        The other arguments are this batch's constants for the scenes of p: `touch` (2, B, N, N),
        `pair_ok`, `reach`, `mask`, and the support pairs (None: none). The x and y parts are
        computed apart, each contiguous.
        """
        dx = p[:, :, None, 0] - p[:, None, :, 0]  # (B, N, N): from j to i
        dy = p[:, :, None, 1] - p[:, None, :, 1]
        pen_x = touch[0] - dx.abs()
        pen_y = touch[1] - dy.abs()
        active = (pen_x > 0) & (pen_y > 0) & pair_ok
        along_x = pen_x <= pen_y
        depth = torch.where(along_x, pen_x, pen_y) * active
        d = torch.where(along_x, dx, dy)
        sign = torch.where(d > 0, 1.0, torch.where(d < 0, -1.0, self.tie))
        push = (depth * sign) / 2.0  # each box of the pair moves half the depth, apart
        out = torch.stack([torch.where(along_x, push, 0.0).sum(dim=2), torch.where(along_x, 0.0, push).sum(dim=2)], dim=-1)
        out = out + (torch.relu(-reach - p) - torch.relu(p - reach))
        if supports is not None and supports.b.numel():
            out = supports.pull(p, out)
        return out * mask


@dataclass(frozen=True)
class _SupportPairs:
    """The (object, support) pairs of a batch: scene b, object i standing on j, in (b, i, j) order.

    `touch` (P, 2) is the centre distance below which the two overlap, plus the clearance (as
    CollisionGuidance.touch); `hold` (P, 2) how far the object's centre may lie from the support's,
    `clearance` inside its edge; `obj` numbers the objects, so that one standing on several
    supports goes onto the nearest one it overlaps.
    """

    b: torch.Tensor
    i: torch.Tensor
    j: torch.Tensor
    touch: torch.Tensor
    hold: torch.Tensor
    obj: torch.Tensor
    objects: int  # obj < objects
    clearance: float

    @classmethod
    def of(cls, on: torch.Tensor, touch: torch.Tensor, sizes: torch.Tensor, clearance: float) -> _SupportPairs:
        """`on` (B, N, N): object i stands on j; `touch` (2, B, N, N); `sizes` (B, N, 2) metres."""
        b, i, j = on.nonzero(as_tuple=True)
        obj = torch.unique_consecutive(b * on.shape[1] + i, return_inverse=True)[1]
        hold = (sizes[b, j] / 2.0 - clearance).clamp(min=0.0)
        return cls(b, i, j, touch[:, b, i, j].T.contiguous(), hold, obj, int(obj.max()) + 1, float(clearance))

    def of_scenes(self, keep: torch.Tensor) -> _SupportPairs:
        """Returns the pairs of the scenes where `keep` (B,) is true, renumbered as keep's rows."""
        k = keep[self.b]
        row = torch.cumsum(keep, 0) - 1
        return _SupportPairs(row[self.b[k]], self.i[k], self.j[k], self.touch[k], self.hold[k], self.obj[k],
                             self.objects, self.clearance)

    def as_numpy(self) -> _SupportPairsNumpy:
        """Returns the pairs as numpy arrays, for CollisionGuidance._project_dense."""
        return _SupportPairsNumpy(*(t.detach().cpu().numpy() for t in (self.b, self.i, self.j)),
                                  *(t.detach().cpu().double().numpy() for t in (self.touch, self.hold)),
                                  self.obj.detach().cpu().numpy(), self.objects, self.clearance)

    def pull(self, p: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
        """Returns `out` plus the support term's step at p (B, N, 2): an object whose box overlaps a
        support moves half of how far its centre lies past `hold` towards it, the support the other
        half (the nearest overlapping support, the first of equals, when there are several)."""
        d = p[self.b, self.i] - p[self.b, self.j]  # (P, 2): from support j to object i
        touching = ((self.touch - d.abs()) > self.clearance).all(dim=1)  # the touch has the clearance in it
        dist = torch.where(touching, d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1], torch.inf)
        n = self.objects
        nearest = torch.full((n,), torch.inf, dtype=dist.dtype, device=dist.device).scatter_reduce(
            0, self.obj, dist, "amin")
        index = torch.arange(dist.numel(), device=dist.device)
        candidate = touching & (dist == nearest[self.obj])
        first = torch.full((n,), dist.numel(), dtype=index.dtype, device=index.device).scatter_reduce(
            0, self.obj, torch.where(candidate, index, dist.numel()), "amin")
        sel = candidate & (index == first[self.obj])
        half = torch.sign(d) * (torch.relu(d.abs() - self.hold) * sel[:, None]) / 2.0
        out = out.index_put((self.b, self.j), half, accumulate=True)  # the support, towards the object
        return out.index_put((self.b, self.i), -half, accumulate=True)  # the object, towards the support


@dataclass(frozen=True)
class _SupportPairsNumpy:
    """_SupportPairs in numpy arrays: its pull, the same step, on numpy centres."""

    b: np.ndarray
    i: np.ndarray
    j: np.ndarray
    touch: np.ndarray
    hold: np.ndarray
    obj: np.ndarray
    objects: int
    clearance: float

    def pull(self, p: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Returns `out` plus _SupportPairs.pull's step at p (B, N, 2)."""
        d = p[self.b, self.i] - p[self.b, self.j]
        touching = ((self.touch - np.abs(d)) > self.clearance).all(axis=1)
        dist = np.where(touching, d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1], np.inf)
        nearest = np.full(self.objects, np.inf)
        np.minimum.at(nearest, self.obj, dist)
        index = np.arange(dist.size)
        candidate = touching & (dist == nearest[self.obj])
        first = np.full(self.objects, dist.size)
        np.minimum.at(first, self.obj, np.where(candidate, index, dist.size))
        sel = candidate & (index == first[self.obj])
        half = np.sign(d) * (np.maximum(np.abs(d) - self.hold, 0.0) * sel[:, None]) / 2.0
        out = out.copy()
        np.add.at(out, (self.b, self.j), half)  # the support, towards the object
        np.add.at(out, (self.b, self.i), -half)  # the object, towards the support
        return out


def guided_score(score_fn: ScoreFn, sde: VESDE, guidance: CollisionGuidance | None,
                 repulsion: Repulsion | None) -> ScoreFn:
    """Returns the score function whose denoised estimate is moved by `repulsion` (the K goals of a
    scene apart), then projected by `guidance` (collisions out); None leaves either step out."""

    def score(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        s = score_fn(x, t)
        sigma = sde.sigma(t).to(x.dtype)
        if repulsion is None and guidance is not None and guidance.dense(x):
            return guidance.dense_score(x, s, sigma)
        w = guidance.weight(sigma) if guidance is not None else None
        r = repulsion.weight(sigma) if repulsion is not None else None
        guide = w is not None and bool((w > 0).any())
        repel = r is not None and bool((r > 0).any())
        if not (guide or repel):
            return s
        var = (sigma * sigma)[:, None, None]
        x0 = x + var * s
        if repel:
            x0 = repulsion.push(x0, r)
        if guide:
            x0 = guidance.project(x0, w)
        return (x0 - x) / var

    return score


def support_matrix(categories: Sequence[str], stacking: Mapping[str, str]) -> torch.Tensor:
    """Returns the (C, C) bool matrix with [object, support] set for each stacking pair (directed)."""
    index = {c: k for k, c in enumerate(categories)}
    m = torch.zeros(len(categories), len(categories), dtype=torch.bool)
    for obj, support in stacking.items():
        if obj in index and support in index:
            m[index[obj], index[support]] = True
    return m


def stacking_matrix(categories: Sequence[str], stacking: Mapping[str, str]) -> torch.Tensor:
    """Returns the (C, C) bool matrix of category pairs allowed to overlap (object on its support),
    symmetric: support_matrix either way round."""
    m = support_matrix(categories, stacking)
    return m | m.T
