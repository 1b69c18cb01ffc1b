"""Solvers of the probability-flow ODE of an SDE, registered by name, with one signature:

    solver(score_fn, x, sde, eps, *, disable=None, **options) -> (x0, nfe)

`score_fn(x, t)` returns the score at x (B, N, 2) and times t (B,); `x` is a draw from the prior
at t = 1; the result is the layout at t = eps (or sigma = 0 for the Karras-schedule solvers)
and the number of score evaluations. Each solver says in one line what it implements.

`options` are the solver's own keys of params.yaml's `sampler` block (conf/sampler/NAME.yaml,
validated by lvdiffusor.diffusion.sampler_config), keyword-only and without defaults: a caller
that leaves one out fails here instead of sampling with a value that conf/ does not hold.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np
import torch
from scipy.integrate import solve_ivp
from tqdm.auto import trange

from lvdiffusor.diffusion.sde import VESDE
from lvdiffusor.errors import LvdError

ScoreFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


class Solver(Protocol):
    def __call__(self, score_fn: ScoreFn, x: torch.Tensor, sde: VESDE, eps: float, *,
                 disable: bool | None = None, **options) -> tuple[torch.Tensor, int]: ...


SOLVERS: dict[str, Solver] = {}


class UnknownSolverError(LvdError, KeyError):
    """A solver name that is not registered."""


def register(name: str) -> Callable[[Solver], Solver]:
    def add(fn: Solver) -> Solver:
        SOLVERS[name] = fn
        return fn
    return add


def get_solver(name: str) -> Solver:
    """Returns the solver registered as `name`."""
    try:
        return SOLVERS[name]
    except KeyError:
        raise UnknownSolverError(f"unknown solver {name!r}; choose one of {sorted(SOLVERS)}") from None


def get_sigmas_karras(n: int, sigma_min: float, sigma_max: float, *, rho: float,
                      device: torch.device | str | None = None) -> torch.Tensor:
    """Returns n noise levels from sigma_max to sigma_min spaced as in Karras et al. (2022, Eq. 5), then 0."""
    ramp = torch.linspace(0, 1, n, device=device, dtype=torch.float64)
    lo, hi = sigma_min ** (1 / rho), sigma_max ** (1 / rho)
    sigmas = (hi + ramp * (lo - hi)) ** rho
    return torch.cat([sigmas, sigmas.new_zeros(1)]).float()


def _full(x: torch.Tensor, value: float | torch.Tensor) -> torch.Tensor:
    return torch.full((x.shape[0],), float(value), device=x.device, dtype=x.dtype)


def _denoise(score_fn: ScoreFn, sde: VESDE, x: torch.Tensor, t: float) -> torch.Tensor:
    """Returns Tweedie's denoised estimate x + sigma(t)^2 score(x, t): the last step to sigma = 0
    of the solvers that stop at t = eps (Song et al. 2021's noise removal)."""
    tt = _full(x, t)
    sigma = sde.sigma(tt)[:, None, None]
    return x + sigma * sigma * score_fn(x, tt)


def _d_dsigma(score_fn: ScoreFn, sde: VESDE, x: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    """Returns dx/dsigma = -sigma * score of the probability-flow ODE written in sigma."""
    t = sde.t_of_sigma(sigma.reshape(1).to(x.dtype)).expand(x.shape[0])
    return -sigma * score_fn(x, t)


@register("rk45")
def sample_rk45(score_fn: ScoreFn, x: torch.Tensor, sde: VESDE, eps: float, *, rtol: float, atol: float,
                denoise: bool, disable: bool | None = None) -> tuple[torch.Tensor, int]:
    """Probability-flow ODE from t = 1 to eps with scipy's RK45 (Dormand-Prince), as in the paper;
    then, with `denoise`, one denoising step to sigma = 0."""
    shape, device, dtype = x.shape, x.device, x.dtype

    def drift(t: float, y: np.ndarray) -> np.ndarray:
        xt = torch.from_numpy(y.astype(np.float32)).reshape(shape).to(device)
        tt = _full(xt, t)
        dx = sde.ode_drift(score_fn(xt, tt), tt[:, None, None])
        return dx.reshape(-1).cpu().numpy().astype(np.float64)

    sol = solve_ivp(drift, (1.0, eps), x.reshape(-1).cpu().numpy().astype(np.float64),
                    rtol=rtol, atol=atol, method="RK45")
    if not sol.success:
        raise RuntimeError(f"rk45: the ODE solver failed: {sol.message}")
    x = torch.from_numpy(sol.y[:, -1]).reshape(shape).to(device=device, dtype=dtype)
    if denoise:
        return _denoise(score_fn, sde, x, eps), int(sol.nfev) + 1
    return x, int(sol.nfev)


@register("euler")
def sample_euler(score_fn: ScoreFn, x: torch.Tensor, sde: VESDE, eps: float, *, steps: int, denoise: bool,
                 disable: bool | None = None) -> tuple[torch.Tensor, int]:
    """Euler's method on the probability-flow ODE over a uniform grid of t from 1 to eps (Song et al. 2021);
    then, with `denoise`, one denoising step to sigma = 0."""
    ts = torch.linspace(1.0, eps, steps + 1, device=x.device, dtype=x.dtype)
    for i in trange(steps, disable=disable, desc="euler", leave=False):
        t = _full(x, ts[i])
        x = x + sde.ode_drift(score_fn(x, t), t[:, None, None]) * (ts[i + 1] - ts[i])
    if denoise:
        return _denoise(score_fn, sde, x, eps), steps + 1
    return x, steps


@register("heun")
def sample_heun(score_fn: ScoreFn, x: torch.Tensor, sde: VESDE, eps: float, *, steps: int, rho: float,
                disable: bool | None = None) -> tuple[torch.Tensor, int]:
    """Heun's 2nd-order method on a Karras schedule, deterministic (Karras et al. 2022, Algorithm 1)."""
    sigmas = get_sigmas_karras(steps, float(sde.sigma(torch.tensor(eps))), sde.sigma_max, rho=rho,
                               device=x.device)
    nfe = 0
    for i in trange(steps, disable=disable, desc="heun", leave=False):
        d = _d_dsigma(score_fn, sde, x, sigmas[i])
        nfe += 1
        dt = sigmas[i + 1] - sigmas[i]
        if sigmas[i + 1] == 0:
            x = x + d * dt  # the last step to sigma = 0 is Euler's
        else:
            x2 = x + d * dt
            d2 = _d_dsigma(score_fn, sde, x2, sigmas[i + 1])
            nfe += 1
            x = x + (d + d2) * (dt / 2)
    return x, nfe


@register("dpm2")
def sample_dpm2(score_fn: ScoreFn, x: torch.Tensor, sde: VESDE, eps: float, *, steps: int, rho: float,
                disable: bool | None = None) -> tuple[torch.Tensor, int]:
    """DPM-Solver-2 (Lu et al. 2022, Algorithm 1): midpoint in log sigma on a Karras schedule, as in k-diffusion."""
    sigmas = get_sigmas_karras(steps, float(sde.sigma(torch.tensor(eps))), sde.sigma_max, rho=rho,
                               device=x.device)
    nfe = 0
    for i in trange(steps, disable=disable, desc="dpm2", leave=False):
        d = _d_dsigma(score_fn, sde, x, sigmas[i])
        nfe += 1
        if sigmas[i + 1] == 0:
            x = x + d * (sigmas[i + 1] - sigmas[i])
        else:
            sigma_mid = sigmas[i].log().lerp(sigmas[i + 1].log(), 0.5).exp()
            x2 = x + d * (sigma_mid - sigmas[i])
            d2 = _d_dsigma(score_fn, sde, x2, sigma_mid)
            nfe += 1
            x = x + d2 * (sigmas[i + 1] - sigmas[i])
    return x, nfe
