"""The variance-exploding SDE of the paper (Song et al. 2021): the one home of sigma(t).

    dx = sqrt(d[sigma^2(t)]/dt) dw,   sigma(t) = sigma_min (sigma_max / sigma_min)^t,  t in [0, 1].

Positions live in normalised units (metres divided by the workspace half-extent), so the data
lie in [-1, 1]^2 per object; sigma_max is chosen against that scale (docs/diffusion.md).
"""

from __future__ import annotations

import math

import torch


class VESDE:
    """The VE SDE with drift 0 and diffusion sigma(t) sqrt(2 log(sigma_max / sigma_min)).

    Both ends are required: they are params.yaml's model.sigma_min and model.sigma_max
    (conf/model/), which the model file records and build_sde passes.
    """

    def __init__(self, *, sigma_min: float, sigma_max: float):
        if not 0 < sigma_min < sigma_max:
            raise ValueError(f"need 0 < sigma_min < sigma_max, got {sigma_min}, {sigma_max}")
        self.sigma_min = float(sigma_min)
        self.sigma_max = float(sigma_max)
        self._log_ratio = math.log(self.sigma_max / self.sigma_min)

    def sigma(self, t: torch.Tensor) -> torch.Tensor:
        """Returns sigma(t) = sigma_min (sigma_max / sigma_min)^t."""
        return self.sigma_min * torch.exp(t * self._log_ratio)

    def t_of_sigma(self, sigma: torch.Tensor) -> torch.Tensor:
        """Returns the time t at which the marginal noise level is `sigma` (inverse of sigma(t))."""
        return torch.log(sigma / self.sigma_min) / self._log_ratio

    def sde(self, x: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Returns (drift, diffusion) of the forward SDE at (x, t); the diffusion has t's shape."""
        return torch.zeros_like(x), self.sigma(t) * math.sqrt(2.0 * self._log_ratio)

    def marginal_prob(self, x0: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Returns (mean, std) of p_t(x | x0) = N(x0, sigma(t)^2 I)."""
        return x0, self.sigma(t)

    def prior_sampling(self, shape: tuple[int, ...], generator: torch.Generator | None = None,
                       device: torch.device | str | None = None) -> torch.Tensor:
        """Returns a draw from the prior N(0, sigma_max^2 I) at t = 1."""
        return torch.randn(shape, generator=generator, device=device) * self.sigma_max

    def ode_drift(self, score: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """Returns dx/dt of the probability-flow ODE, -sigma(t) sigma'(t) score (paper, Eq. 4).

        `t` broadcasts against `score` (e.g. shape (B, 1, 1) for scores (B, N, 2)).
        """
        s = self.sigma(t)
        return -(s * s * self._log_ratio) * score

    def __repr__(self) -> str:
        return f"VESDE(sigma_min={self.sigma_min}, sigma_max={self.sigma_max})"
