"""Goal layouts from a trained model: K samples per scene, batched over scenes and samples."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from lvdiffusor.diffusion.batching import PaddedScenes
from lvdiffusor.diffusion.config import MAX_TEMPERATURE, GuidanceConfig
from lvdiffusor.diffusion.guidance import (DEFAULT_GUIDANCE, CollisionGuidance, guided_score, stacking_matrix,
                                          support_matrix)
from lvdiffusor.diffusion.model import GoalModel
from lvdiffusor.diffusion.samplers import ScoreFn, get_solver
from lvdiffusor.scene import Scene

# What the Python API samples at when it is given no sampler block: the default of
# conf/sampler/_common.yaml, which stays the one home of the value (a test keeps this equal to it).
DEFAULT_TEMPERATURE = 0.8

# Scenes per network call: keeps the O(N^2) messages in cache (forward at ~40% of matmul peak
# on a CPU at 512, ~20% at 4000; see docs/diffusion.md).
CHUNK_SCENES = 512


@dataclass(frozen=True)
class GoalSamples:
    """Per scene an array (K, N_i, 2) of goal centres in metres, and the solver's NFE."""

    positions: list[np.ndarray]
    nfe: int


def score_function(model: GoalModel, batch: PaddedScenes, chunk: int = CHUNK_SCENES) -> ScoreFn:
    """Returns score_fn(x, t) of the model conditioned on the batch's sizes and categories."""
    net = model.score_net

    def score_fn(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        with torch.inference_mode():
            if x.shape[0] <= chunk:
                return net(x, t, batch.sizes, batch.categories, batch.mask)
            return torch.cat([
                net(x[k:k + chunk], t[k:k + chunk], batch.sizes[k:k + chunk],
                    batch.categories[k:k + chunk], batch.mask[k:k + chunk])
                for k in range(0, x.shape[0], chunk)
            ])

    return score_fn


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Runs the block with `n` torch threads (0: as it is), then restores the number."""
    if n <= 0:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def draw_goals(model: GoalModel, scenes: Sequence[Scene], num_samples: int, solver: str = "heun",
               solver_cfg: Mapping | None = None, seed: int = 0, disable: bool | None = True) -> GoalSamples:
    """Returns K goal layouts per scene, clipped into the workspace, and the solver's NFE.

    `solver_cfg` is params.yaml's `sampler` block: the solver's options, `num_threads` (torch
    threads while sampling; absent or 0: torch's default), `temperature` (the prior's noise is
    scaled by it; absent: 1, the model's own distribution) and, under `guidance`, the collision
    guidance (lvdiffusor.diffusion.guidance; absent or weight 0: unguided). None means the
    solver's defaults with the default collision guidance and temperature (DEFAULT_GUIDANCE,
    DEFAULT_TEMPERATURE).
    """
    if num_samples < 1:
        raise ValueError(f"num_samples must be at least 1, got {num_samples}")
    cfg = dict(solver_cfg) if solver_cfg is not None else {
        "guidance": DEFAULT_GUIDANCE, "num_threads": 1, "temperature": DEFAULT_TEMPERATURE}
    threads = int(cfg.pop("num_threads", 0) or 0)
    temperature = float(cfg.pop("temperature", 1.0))
    if not 0.0 < temperature <= MAX_TEMPERATURE:
        raise ValueError(f"sampler.temperature must be in (0, {MAX_TEMPERATURE:g}], got {temperature}")
    guidance = GuidanceConfig.from_mapping(cfg.pop("guidance", None))
    options = {k: v for k, v in cfg.items() if k != "name"}
    solve = get_solver(solver)
    batch = model.encode(scenes).repeat(num_samples)
    gen = torch.Generator(device=model.device).manual_seed(int(seed))
    prior = model.sde.prior_sampling(tuple(batch.x.shape), generator=gen, device=model.device)
    x = prior * (batch.mask[..., None] * temperature)
    score = score_function(model, batch)
    if guidance is not None:
        stacked = stacking_matrix(model.categories, model.stacking)
        supports = support_matrix(model.categories, model.stacking)
        score = guided_score(score, model.sde, CollisionGuidance(guidance, batch, model.half_extent, stacked, supports))
    with torch_threads(threads):
        x0, nfe = solve(score, x, model.sde, model.eps, disable=disable, **options)
    xy = (x0.detach().cpu().double().numpy() * np.asarray(model.half_extent))
    out = []
    for s, scene in enumerate(scenes):
        n = len(scene.objects)
        block = xy[s * num_samples:(s + 1) * num_samples, :n]
        if not np.isfinite(block).all():
            raise FloatingPointError(f"scene {scene.id}: the solver {solver!r} produced non-finite positions")
        sizes = scene.sizes()
        out.append(np.stack([model.workspace.clip_centres(k, sizes) for k in block]))
    return GoalSamples(out, int(nfe))


def sample_goals(model: GoalModel, scenes: Sequence[Scene], num_samples: int, solver: str = "heun",
                 solver_cfg: Mapping | None = None, seed: int = 0) -> list[np.ndarray]:
    """Returns per scene an array (K, N_i, 2) of goal centres in metres, in input object order.

    Without `solver_cfg`, the solver's defaults, the default collision guidance and temperature.
    Every box lies in the workspace. An unknown category, an empty scene or too many objects
    raise SceneInputError naming the scene and the field.
    """
    return draw_goals(model, scenes, num_samples, solver, solver_cfg, seed).positions
