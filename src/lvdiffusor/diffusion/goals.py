"""Goal layouts from a trained model: K samples per scene, batched over scenes and samples."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from lvdiffusor.diffusion.batching import PaddedScenes
from lvdiffusor.diffusion.guidance import CollisionGuidance, guided_score, stacking_matrix, support_matrix
from lvdiffusor.diffusion.model import GoalModel
from lvdiffusor.diffusion.pose import yaw_of_state
from lvdiffusor.diffusion.repulsion import Repulsion
from lvdiffusor.diffusion.sampler_config import load_draw_config
from lvdiffusor.diffusion.samplers import ScoreFn, get_solver
from lvdiffusor.geometry import footprints
from lvdiffusor.scene import Scene

# Scenes per network call: keeps the O(N^2) messages in cache (forward at ~40% of matmul peak
# on a CPU at 512, ~20% at 4000; see docs/diffusion.md).
CHUNK_SCENES = 512


@dataclass(frozen=True)
class GoalSamples:
    """Per scene an array (K, N_i, 2) of goal centres in metres and one (K, N_i) of goal yaws
    (radians, in lvdiffusor.geometry.fold_yaw's range of each object's symmetry, 0 for a round
    one; a position-only model keeps each object's yaw as the scene gives it), and the solver's NFE."""

    positions: list[np.ndarray]
    nfe: int
    yaws: list[np.ndarray]


def score_function(model: GoalModel, batch: PaddedScenes, chunk: int = CHUNK_SCENES) -> ScoreFn:
    """Returns score_fn(x, t) of the model conditioned on the batch's sizes and categories."""
    net = model.score_net

    def score_fn(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        with torch.inference_mode():
            if x.shape[0] <= chunk:
                return net(x, t, batch.sizes, batch.categories, batch.mask, *_condition(batch))
            parts = []
            for k in range(0, x.shape[0], chunk):
                b = batch.slice(k, k + chunk)
                parts.append(net(x[k:k + chunk], t[k:k + chunk], b.sizes, b.categories, b.mask, *_condition(b)))
            return torch.cat(parts)

    return score_fn


def _condition(batch: PaddedScenes) -> tuple:
    """Returns the function argument of a joint model's network call, () for a per-domain model."""
    return () if batch.function is None else (batch.function,)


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


def orthogonal_prior(sigma: float, counts, k: int, width: int, generator: torch.Generator,
                     device=None, dims: int = 2) -> torch.Tensor:
    """Returns prior draws of shape (len(counts), width, dims) for rows that hold k samples of each
    scene in a row (`counts`: the object count of each row, as PaddedScenes.repeat gives them):
    within a scene of n objects the k draws are orthogonal in R^(dims n), in blocks of
    dims n when k > dims n, each scaled to the length of an independent N(0, sigma^2 I) draw.

    A Haar-random orthonormal frame (QR of a Gaussian matrix, signs fixed by R's diagonal) times a
    chi-distributed length is exactly N(0, sigma^2 I) for each draw alone (Yu et al. 2016,
    "Orthogonal random features"), so every goal comes from the model's distribution; only the
    k draws of one scene are no longer independent: no two start in nearly the same direction.
    """
    counts = np.asarray(counts)
    if len(counts) % k:
        raise ValueError(f"{len(counts)} rows are not {k} samples of each scene")
    per_scene = counts[::k]
    out = torch.zeros(len(counts), width, dims, dtype=torch.float64)
    for n in np.unique(per_scene).tolist():  # one batched QR per object count
        scenes = np.flatnonzero(per_scene == n)
        d = dims * n
        blocks = []
        for start in range(0, k, d):
            m = min(d, k - start)
            q, r = torch.linalg.qr(torch.randn(len(scenes), d, m, generator=generator, dtype=torch.float64))
            q = q * torch.sign(torch.diagonal(r, dim1=-2, dim2=-1))[:, None, :]  # Haar: the QR's signs removed
            length = torch.randn(len(scenes), m, d, generator=generator, dtype=torch.float64).norm(dim=-1)
            blocks.append(q.transpose(1, 2) * length[..., None])  # (scenes, m, d)
        rows = (scenes[:, None] * k + np.arange(k)[None, :]).reshape(-1)
        out[torch.from_numpy(rows), :n] = torch.cat(blocks, dim=1).reshape(len(scenes) * k, n, dims)
    return (out * sigma).to(device=device, dtype=torch.float32)


def draw_goals(model: GoalModel, scenes: Sequence[Scene], num_samples: int, solver: str,
               solver_cfg: Mapping[str, Any], seed: int, disable: bool | None = True) -> GoalSamples:
    """Returns K goal layouts per scene (centres and yaws), clipped into the workspace, and the
    solver's NFE.

    `solver_cfg` is params.yaml's `sampler` block (its `name` optional; where given it must be
    `solver`), every key required, as conf/sampler/ composes it: the solver's options,
    `num_threads` (torch threads while sampling; 0: torch's default), `temperature` (the prior's
    noise is scaled by it; 1: the model's own distribution), `prior` (iid or orthogonal, see
    orthogonal_prior), `repulsion` (the particle guidance between the K goals of a scene,
    lvdiffusor.diffusion.repulsion; weight 0 or K = 1: none), and `guidance`, the collision guidance
    (lvdiffusor.diffusion.guidance), the one key that may be left out (or None, or weight 0):
    unguided. A missing or bad key raises DiffusionConfigError naming it.
    """
    if num_samples < 1:
        raise ValueError(f"num_samples must be at least 1, got {num_samples}")
    solve = get_solver(solver)
    cfg = load_draw_config(solver, solver_cfg)
    batch = model.encode(scenes).repeat(num_samples)
    gen = torch.Generator(device=model.device).manual_seed(int(seed))
    if cfg.prior == "iid":
        noise = model.sde.prior_sampling(tuple(batch.x.shape), generator=gen, device=model.device)
    else:
        noise = orthogonal_prior(model.sde.sigma_max, batch.counts, num_samples, batch.x.shape[1], gen,
                                 model.device, dims=batch.x.shape[-1])
    x = noise * (batch.state_mask() * cfg.temperature)
    score = score_function(model, batch)
    collision = repel = None
    if cfg.guidance is not None and cfg.guidance.weight > 0:
        stacked = stacking_matrix(model.categories, model.stacking)
        supports = support_matrix(model.categories, model.stacking)
        collision = CollisionGuidance(cfg.guidance, batch, model.half_extent, stacked, supports)
    if cfg.repulsion.weight > 0 and num_samples > 1:
        repel = Repulsion(cfg.repulsion, batch, num_samples, model.half_extent)
    if collision is not None or repel is not None:
        score = guided_score(score, model.sde, collision, repel)
    with torch_threads(cfg.num_threads):
        x0, nfe = solve(score, x, model.sde, model.eps, disable=disable, **cfg.solver_options())
    x0 = x0.detach()
    xy = (x0[..., :2].cpu().double().numpy() * np.asarray(model.half_extent))
    turned = x0.shape[-1] > 2
    yaw = yaw_of_state(x0[..., 2:].double(), batch.orders, model.orientation).cpu().numpy() if turned else None
    out, yaws = [], []
    for s, scene in enumerate(scenes):
        n = len(scene.objects)
        rows = slice(s * num_samples, (s + 1) * num_samples)
        block = xy[rows, :n]
        if not np.isfinite(block).all() or (turned and not np.isfinite(yaw[rows, :n]).all()):
            raise FloatingPointError(f"scene {scene.id}: the solver {solver!r} produced non-finite poses")
        if turned:
            turns = yaw[rows, :n]
            sizes = scene.sizes()
            out.append(np.stack([model.workspace.clip_centres(k, footprints(sizes, t)) for k, t in zip(block, turns)]))
        else:
            turns = np.repeat(scene.yaws()[None, :], num_samples, axis=0)
            sizes = scene.footprints()
            out.append(np.stack([model.workspace.clip_centres(k, sizes) for k in block]))
        yaws.append(turns)
    return GoalSamples(out, int(nfe), yaws)


def sample_goals(model: GoalModel, scenes: Sequence[Scene], num_samples: int, solver: str,
                 solver_cfg: Mapping[str, Any], seed: int) -> list[np.ndarray]:
    """Returns per scene an array (K, N_i, 2) of goal centres in metres, in input object order.

    `solver_cfg` is params.yaml's `sampler` block, as draw_goals takes it. Every box lies in the
    workspace. An unknown category, an empty scene or too many objects raise SceneInputError
    naming the scene and the field.
    """
    return draw_goals(model, scenes, num_samples, solver, solver_cfg, seed).positions
