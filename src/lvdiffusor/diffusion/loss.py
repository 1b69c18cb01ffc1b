"""Denoising score matching built from an SDE (Vincent 2011; Song et al. 2021, Eq. 7).

    L(theta) = E_t E_x0 E_xt [ lambda(t) || s_theta(x_t, t) - (x0 - x_t) / sigma(t)^2 ||^2 ],
    t ~ U(eps, 1), x_t ~ N(x0, sigma(t)^2 I), lambda(t) = sigma(t)^2.

t ~ U(eps, 1) makes log sigma uniform over [log sigma(eps), log sigma_max]. Training may instead
draw log sigma from a normal truncated to that range (Karras et al. 2022, "EDM"; its mean and std
are train.log_sigma_mean and train.log_sigma_std), which spends the steps on the noise levels where
a layout takes its shape; the weight lambda stays sigma^2, so only the share of each noise level
changes.

With x_t = x0 + sigma z this is || sigma s_theta(x_t, t) + z ||^2: summed over the objects and
coordinates of a scene (padded objects excluded, and a round object's yaw coordinates, which
have nothing to learn), averaged over scenes.

A wrapped yaw (model.orientation wrapped) is noised on the real line like a position, and the
network reads it only modulo a turn (lvdiffusor.diffusion.pose.yaw_inputs): the regression onto
z then learns the expectation of the score over the windings, which is the score of the wrapped
normal, so the same loss serves (as for torsion angles in DiffDock, Corso et al. 2023).
"""

from __future__ import annotations

import torch

from lvdiffusor.diffusion.batching import PaddedScenes
from lvdiffusor.diffusion.sde import VESDE


class DSMLoss:
    """Returns the DSM loss of a score network on a batch; the noise comes from a generator.

    `eps` is params.yaml's model.eps (the model file records it: GoalModel.eps).
    """

    def __init__(self, sde: VESDE, *, eps: float):
        self.sde = sde
        self.eps = float(eps)

    def draw(self, batch: PaddedScenes, generator: torch.Generator,
             log_normal: tuple[float, float] | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Returns (t, z): t ~ U(eps, 1) per scene, z ~ N(0, I) per live coordinate of the state
        (zero where padded, and on a round object's yaw).

        `log_normal=(mean, std)`: log sigma(t) ~ N(mean, std^2) truncated to [sigma(eps), sigma_max]
        instead (by the inverse CDF of one uniform draw, so the generator advances as for U(eps, 1)).
        """
        b, n = batch.mask.shape
        device = batch.x.device
        u = torch.rand(b, generator=generator, device=device)
        if log_normal is None:
            t = u * (1.0 - self.eps) + self.eps
        else:
            mean, std = log_normal
            ends = self.sde.sigma(torch.tensor([self.eps, 1.0], dtype=torch.float64)).log()
            lo, hi = torch.special.ndtr((ends - mean) / std).tolist()
            log_sigma = mean + std * torch.special.ndtri(lo + u * (hi - lo))
            t = self.sde.t_of_sigma(log_sigma.exp()).clamp(self.eps, 1.0)
        z = torch.randn(b, n, batch.x.shape[-1], generator=generator, device=device) * batch.state_mask()
        return t, z

    def __call__(self, score_net: torch.nn.Module, batch: PaddedScenes, t: torch.Tensor,
                 z: torch.Tensor) -> torch.Tensor:
        mean, std = self.sde.marginal_prob(batch.x, t)
        std = std[:, None, None]
        xt = mean + std * z
        # a joint model's network also reads each scene's function (a per-domain one is called as before)
        cond = () if batch.function is None else (batch.function,)
        score = score_net(xt, t, batch.sizes, batch.categories, batch.mask, *cond)
        # lambda(t) = sigma^2: sigma^2 || s + z / sigma ||^2 = || sigma s + z ||^2
        residual = score * std + z
        return residual.square().sum(dim=(1, 2)).mean()
