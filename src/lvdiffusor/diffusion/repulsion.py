"""Particle guidance: the K goals of one scene repel each other while they are sampled.

The K goals of a scene are K solutions of the probability-flow ODE. Drawn independently, two of
them may settle on the same arrangement, and the K goals then cover fewer of the ways to set the
scene. Particle guidance (Corso et al., ICLR 2024, "Particle Guidance: non-I.I.D. diverse
sampling with diffusion models") adds to the score of each sample the gradient of a repulsive
potential over the samples of the same condition, so that the K samples spread over the modes.

Here the potential is a Gaussian kernel on the denoised estimates (Tweedie's formula,
D(x, sigma) = x + sigma^2 s(x, sigma), in metres, all objects of a layout as one vector), with
the median heuristic for the bandwidth per scene (Liu and Wang 2016, SVGD):

    k_ij = exp(-|D_i - D_j|^2 / h),   h = median over pairs of |D_i - D_j|^2 / log K,

and each evaluation moves the estimate of goal i by `weight` times

    sum over j != i of k_ij (D_i - D_j),

which is h/2 times the gradient of -sum_j k_ij: a displacement in metres, of the order of the
spread of the K estimates, so that `weight` is a pure number and the same in every domain. The
guided score is (D~ - x) / sigma^2, so every solver sees an ordinary score function (RK45
included), as with collision guidance, which acts after it on the same estimate.

The weight is `weight` at and above `sigma_full` and ramps to 0 at `sigma_end` (linear in log
sigma): the arrangement of a layout is chosen at the middle noise levels, and below them the
repulsion would only blur the details, which the collision guidance then sets. With K = 1 there
is nothing to repel, and a goal is the model's as without it. With repulsion the K goals of a
scene are no longer K independent draws: each one alone is no longer exactly a draw of the model.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

from lvdiffusor.diffusion.batching import PaddedScenes
from lvdiffusor.diffusion.sampler_config import RepulsionConfig


class Repulsion:
    """The repulsion between the K goals of each scene of a padded batch (k rows per scene, in a row)."""

    def __init__(self, cfg: RepulsionConfig, batch: PaddedScenes, k: int, half_extent: Sequence[float]):
        if k < 2:
            raise ValueError(f"repulsion needs at least 2 samples per scene, got {k}")
        if batch.x.shape[0] % k:
            raise ValueError(f"{batch.x.shape[0]} rows are not {k} samples of each scene")
        self.cfg = cfg
        self.k = k
        self.half = torch.as_tensor(list(half_extent), dtype=batch.x.dtype, device=batch.x.device)
        self.mask = batch.mask[..., None].to(batch.x.dtype)
        self.log_k = math.log(k)
        self._pairs = torch.triu_indices(k, k, 1, device=batch.x.device)

    def weight(self, sigma: torch.Tensor) -> torch.Tensor:
        """Returns the repulsion's weight at each sample's noise level: 0 at and below sigma_end."""
        c = self.cfg
        lo, hi = math.log(c.sigma_end), math.log(c.sigma_full)
        if hi == lo:
            ramp = (sigma > c.sigma_end).to(sigma.dtype)
        else:
            ramp = ((torch.log(sigma) - lo) / (hi - lo)).clamp(0.0, 1.0)
        return c.weight * ramp

    def push(self, x0: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
        """Returns the denoised estimates x0 (normalised, (B, N, D)) moved apart, each by `weight` (B,)
        times its kernel-weighted displacement from the other estimates of its scene: their
        positions (the yaw coordinates of a state that has them are left as they are)."""
        if x0.shape[-1] > 2:
            return torch.cat([self.push(x0[..., :2], weight), x0[..., 2:]], dim=-1)
        b, n, _ = x0.shape
        p = (x0 * self.half * self.mask).reshape(b // self.k, self.k, n * 2)  # metres, one vector a goal
        diff = p[:, :, None, :] - p[:, None, :, :]  # (S, K, K, 2N): from j to i
        d2 = diff.square().sum(dim=-1)
        # quantile, not median: torch's median takes the lower middle value of an even count of pairs
        median = d2[:, self._pairs[0], self._pairs[1]].quantile(0.5, dim=1)
        h = (median / self.log_k).clamp_min(torch.finfo(d2.dtype).tiny)
        kernel = torch.exp(-d2 / h[:, None, None])  # the diagonal's displacement is 0
        step = torch.einsum("sij,sijd->sid", kernel, diff).reshape(b, n, 2)
        return x0 + weight[:, None, None] * step / self.half * self.mask
