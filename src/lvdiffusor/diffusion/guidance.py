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
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import torch

from lvdiffusor.diffusion.batching import PaddedScenes
from lvdiffusor.diffusion.config import GuidanceConfig
from lvdiffusor.diffusion.samplers import ScoreFn
from lvdiffusor.diffusion.sde import VESDE


# What the Python API samples with when it is given no sampler block: the default of
# conf/sampler/guidance/collision.yaml, which stays the one home of the values (a test keeps
# this equal to it).
DEFAULT_GUIDANCE = {"weight": 1.5, "sigma_start": 2.0, "sigma_full": 0.2, "iterations": 16,
                    "clearance": 0.002, "inset": 0.001, "support": True}


class CollisionGuidance:
    """The penalty's projection for one padded batch: which pairs may not overlap, and the box sizes."""

    def __init__(self, cfg: GuidanceConfig, batch: PaddedScenes, half_extent: Sequence[float],
                 stacked: torch.Tensor, supports: torch.Tensor | None = None):
        """`stacked` is a (C, C) bool matrix over category indices: pairs allowed to overlap;
        `supports` (C, C) says which category stands on which (support_matrix), used with `cfg.support`."""
        self.cfg = cfg
        dev = batch.x.device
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
        # Support: on[b, i, j] when object i stands on j's category; i's centre must stay `clearance`
        # inside j's box (hold, (2, B, 1, N)) whenever their boxes overlap. None: no such pair.
        self.on = self.hold = None
        if cfg.support and supports is not None:
            on = supports.to(dev)[cats[:, :, None], cats[:, None, :]] & mask[:, :, None] & mask[:, None, :] & ~eye
            if bool(on.any()):
                self.on = on
                self.hold = (s / 2.0 - cfg.clearance).clamp(min=0.0).movedim(-1, 0)[:, :, None, :].contiguous()

    def weight(self, sigma: torch.Tensor) -> torch.Tensor:
        """Returns the guidance weight at each sample's noise level: 0 above sigma_start."""
        c = self.cfg
        lo, hi = math.log(c.sigma_full), math.log(c.sigma_start)
        if hi == lo:
            ramp = (sigma <= c.sigma_start).to(sigma.dtype)
        else:
            ramp = ((hi - torch.log(sigma)) / (hi - lo)).clamp(0.0, 1.0)
        return c.weight * ramp

    def project(self, x0: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
        """Returns the layouts x0 (normalised, (B, N, 2)) after `iterations` steps down the penalty.

        A scene whose push is zero (no overlap, every box inside) keeps that layout, and so a zero
        push, for the iterations left: it leaves the computation, which then runs on the scenes
        still in conflict only. The result is the same, to the bit, as stepping every scene.
        """
        p = x0 * self.half
        rows = None  # the scenes still in the computation (None: all of them)
        q, w, touch, ok, reach, mask = p, weight[:, None, None], self.touch, self.pair_ok, self.reach, self.mask
        on, hold = self.on, self.hold
        for _ in range(self.cfg.iterations):
            push = self._push(q, touch, ok, reach, mask, on, hold)
            moving = push.ne(0).flatten(1).any(dim=1)
            if not bool(moving.all()):
                rows = torch.arange(p.shape[0], device=p.device) if rows is None else rows
                p[rows[~moving]] = q[~moving]
                rows, q, push, w, ok, reach, mask = (t[moving] for t in (rows, q, push, w, ok, reach, mask))
                touch = touch[:, moving]
                if on is not None:
                    on, hold = on[moving], hold[:, moving]
                if rows.numel() == 0:
                    break
            q = q + w * push
        if rows is None:
            p = q
        elif rows.numel():
            p[rows] = q
        return p / self.half

    def _push(self, p: torch.Tensor, touch: torch.Tensor, pair_ok: torch.Tensor, reach: torch.Tensor,
              mask: torch.Tensor, on: torch.Tensor | None = None, hold: torch.Tensor | None = None) -> torch.Tensor:
        """Returns -1/4 of the penalty's gradient at p (metres): the step at weight 1.

        The other arguments are this batch's constants for the scenes of p: `touch` (2, B, N, N),
        `pair_ok`, `reach`, `mask`, and the support pairs `on` and `hold` (None: none). The x and y
        parts are computed apart, each contiguous.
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
        if on is not None:
            out = out + self._support_pull(dx, dy, pen_x, pen_y, on, hold)
        return out * mask

    def _support_pull(self, dx: torch.Tensor, dy: torch.Tensor, pen_x: torch.Tensor, pen_y: torch.Tensor,
                      on: torch.Tensor, hold: torch.Tensor) -> torch.Tensor:
        """Returns the support term's step (B, N, 2): an object whose box overlaps a support moves
        half of how far its centre lies past that support's `hold` towards it, the support the
        other half (the nearest overlapping support, when there are several)."""
        c = self.cfg.clearance
        touching = on & (pen_x > c) & (pen_y > c)  # pen includes the clearance: this is a true overlap
        dist = torch.where(touching, dx * dx + dy * dy, torch.inf)
        nearest = torch.zeros_like(touching).scatter_(2, dist.argmin(dim=2, keepdim=True), True)
        sel = touching & nearest
        over_x = torch.relu(dx.abs() - hold[0]) * sel  # dx from support j to object i
        over_y = torch.relu(dy.abs() - hold[1]) * sel
        half_x, half_y = torch.sign(dx) * over_x / 2.0, torch.sign(dy) * over_y / 2.0
        # object i moves by -half (towards j), support j by +half (towards i)
        return torch.stack([half_x.sum(dim=1) - half_x.sum(dim=2), half_y.sum(dim=1) - half_y.sum(dim=2)], dim=-1)


def guided_score(score_fn: ScoreFn, sde: VESDE, guidance: CollisionGuidance) -> ScoreFn:
    """Returns the score function whose denoised estimate is projected by `guidance`."""

    def score(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        s = score_fn(x, t)
        sigma = sde.sigma(t).to(x.dtype)
        w = guidance.weight(sigma)
        if not bool((w > 0).any()):
            return s
        var = (sigma * sigma)[:, None, None]
        x0 = x + var * s
        return (guidance.project(x0, w) - x) / var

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
