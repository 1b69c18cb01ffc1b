"""Particle guidance (diffusion.repulsion): the schedule, the push between the K estimates of a
scene, and sampling with every registered solver from a two-mode score, where the repulsion makes
the K goals of a scene cover both modes more often than independent draws do."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_diffusion import sampler_block, upright
from torch import nn

from lvdiffusor.diffusion import SOLVERS, VESDE, draw_goals, pad_scenes
from lvdiffusor.diffusion.model import GoalModel
from lvdiffusor.diffusion.repulsion import Repulsion
from lvdiffusor.diffusion.sampler_config import GuidanceConfigError, RepulsionConfig
from lvdiffusor.scene import Scene, SceneObject, Workspace

CATEGORIES = ["plate", "fork", "cup"]
WS = Workspace(0.9, 0.6)
HALF = [0.45, 0.3]
CFG = RepulsionConfig(weight=1.0, sigma_full=0.5, sigma_end=0.1)


def _scene(sid: str, n: int) -> Scene:
    return Scene(sid, [SceneObject(CATEGORIES[i], 0.05, 0.05, 0.0, 0.0) for i in range(n)])


def test_the_weight_is_full_above_sigma_full_and_ramps_to_zero_at_sigma_end():
    batch = pad_scenes([_scene("a", 2)], CATEGORIES, HALF, 4, require_positions=True, **upright(CATEGORIES)).repeat(2)
    r = Repulsion(CFG, batch, 2, HALF)
    w = r.weight(torch.tensor([5.0, 0.5, float(np.sqrt(0.05)), 0.1, 0.01])).tolist()
    assert w == pytest.approx([1.0, 1.0, 0.5, 0.0, 0.0], abs=1e-6)


def test_a_push_moves_the_goals_of_each_scene_apart_and_leaves_other_scenes_and_padding_alone():
    k = 3
    batch = pad_scenes([_scene("a", 2), _scene("b", 3)], CATEGORIES, HALF, 4, require_positions=True,
                       **upright(CATEGORIES)).repeat(k)
    r = Repulsion(CFG, batch, k, HALF)
    gen = torch.Generator().manual_seed(0)
    x0 = torch.randn(2 * k, 3, 2, generator=gen) * 0.2 * batch.mask[..., None]
    w = torch.full((2 * k,), 0.5)
    out = r.push(x0, w)
    assert batch.x.shape[1] == 3 and torch.all(out[:k, 2:] == 0)  # scene a's padding stays 0
    for s in range(2):
        before = torch.pdist(x0[s * k:(s + 1) * k].flatten(1))
        after = torch.pdist(out[s * k:(s + 1) * k].flatten(1))
        assert torch.all(after > before)
    # scene a's push does not see scene b, and it moves with a translation of scene a
    other = x0.clone()
    other[k:] += 0.3
    other[:k, :2] += torch.tensor([0.1, -0.2])
    moved = r.push(other, w)
    assert torch.allclose(moved[:k, :2] - torch.tensor([0.1, -0.2]), out[:k, :2], atol=1e-6)
    # weight 0 leaves the estimates as they are
    assert torch.equal(r.push(x0, torch.zeros(2 * k)), x0)


def test_the_push_has_the_size_of_the_formula():
    # K = 2: h = |D1 - D2|^2 / log 2, so k_12 = 1/2 and goal 1 moves by weight * (D1 - D2) / 2
    batch = pad_scenes([_scene("a", 2)], CATEGORIES, HALF, 4, require_positions=True, **upright(CATEGORIES)).repeat(2)
    r = Repulsion(CFG, batch, 2, HALF)
    x0 = torch.tensor([[[0.1, 0.2], [-0.3, 0.0]], [[0.0, -0.1], [0.2, 0.4]]], dtype=batch.x.dtype)
    w = torch.tensor([0.4, 0.8], dtype=batch.x.dtype)
    out = r.push(x0, w)
    assert torch.allclose(out[0], x0[0] + 0.4 * 0.5 * (x0[0] - x0[1]), atol=1e-6)
    assert torch.allclose(out[1], x0[1] + 0.8 * 0.5 * (x0[1] - x0[0]), atol=1e-6)
    # K = 4, against the docstring's formula written out in metres, pair by pair
    k = 4
    batch = pad_scenes([_scene("a", 3)], CATEGORIES, HALF, 4, require_positions=True, **upright(CATEGORIES)).repeat(k)
    r = Repulsion(CFG, batch, k, HALF)
    x0 = torch.randn(k, 3, 2, generator=torch.Generator().manual_seed(1), dtype=batch.x.dtype) * 0.3
    out = r.push(x0, torch.full((k,), 0.7, dtype=batch.x.dtype)).numpy()
    p = [(x0[i].numpy() * np.array(HALF)).ravel() for i in range(k)]
    d2 = {(i, j): float(np.sum((p[i] - p[j]) ** 2)) for i in range(k) for j in range(k)}
    h = float(np.median([d2[i, j] for i in range(k) for j in range(i + 1, k)])) / np.log(k)
    for i in range(k):
        step = sum(np.exp(-d2[i, j] / h) * (p[i] - p[j]) for j in range(k) if j != i)
        want = x0[i].numpy() + 0.7 * step.reshape(3, 2) / np.array(HALF)
        assert np.allclose(out[i], want, atol=1e-6)


def test_bad_blocks_are_named_and_one_sample_has_nothing_to_repel():
    with pytest.raises(GuidanceConfigError, match="sigma_end"):
        RepulsionConfig.from_mapping({"weight": 1.0, "sigma_full": 0.1, "sigma_end": 0.5})
    with pytest.raises(GuidanceConfigError, match="strength"):
        RepulsionConfig.from_mapping({**CFG.model_dump(), "strength": 1.0})
    assert RepulsionConfig.from_mapping({**CFG.model_dump(), "weight": 0.0}) is None
    batch = pad_scenes([_scene("a", 2)], CATEGORIES, HALF, 4, require_positions=True, **upright(CATEGORIES))
    with pytest.raises(ValueError, match="at least 2"):
        Repulsion(CFG, batch, 1, HALF)


class _TwoPoints(nn.Module):
    """The exact score of two point masses, at `left` (weight 0.9) and `right` (0.1), blurred by the SDE."""

    def __init__(self, left: torch.Tensor, right: torch.Tensor, sde: VESDE):
        super().__init__()
        self.modes = torch.stack([left, right])  # (2, N, 2)
        self.log_w = torch.log(torch.tensor([0.9, 0.1]))
        self.sde = sde

    def forward(self, x, t, sizes, categories, mask):
        sigma = self.sde.sigma(t)[:, None, None, None]
        diff = self.modes[None, :, : x.shape[1]] - x[:, None]  # (B, 2, N, 2)
        logp = self.log_w[None] - (diff.square() * mask[:, None, :, None]).sum(dim=(2, 3)) / (2 * sigma[:, :, 0, 0] ** 2)
        resp = torch.softmax(logp, dim=1)[:, :, None, None]
        return (resp * diff).sum(dim=1) / sigma[:, 0] ** 2 * mask[..., None]


def _model() -> GoalModel:
    sde = VESDE(sigma_min=0.01, sigma_max=5.0)
    left = torch.tensor([[-0.5, 0.0]])
    score = _TwoPoints(left, -left, sde)
    return GoalModel(score, sde, "t", CATEGORIES, WS, 4, {"eps": 1e-3, "orientation": "none"}, {}, torch.device("cpu"))


def _both_modes(goals: list[np.ndarray]) -> float:
    """The share of scenes whose K goals hold both modes (x < 0 and x > 0)."""
    return float(np.mean([(g[:, 0, 0] < 0).any() and (g[:, 0, 0] > 0).any() for g in goals]))


@pytest.mark.parametrize("solver", sorted(SOLVERS))
def test_every_solver_spreads_the_goals_of_a_scene_over_both_modes(solver):
    # Two independent goals hold both modes in 2 * 0.9 * 0.1 = 18% of scenes; repelled, over 45% do.
    model = _model()
    scenes = [_scene(f"s{i}", 1) for i in range(200)]
    opts = sampler_block(solver, **{"rk45": {"rtol": 1e-4, "atol": 1e-4}}.get(solver, {}))
    block = {"weight": 10.0, "sigma_full": 1.0, "sigma_end": 0.1}
    plain = draw_goals(model, scenes, 2, solver, opts, seed=0).positions
    repelled = draw_goals(model, scenes, 2, solver, {**opts, "repulsion": block}, seed=0).positions
    assert 0.1 < _both_modes(plain) < 0.27, solver
    assert _both_modes(repelled) > 0.45, solver
    # each goal still lies at one of the modes: the repulsion chose between them, it did not scatter
    xy = np.concatenate(repelled)[:, 0]
    assert np.abs(np.abs(xy[:, 0]) - 0.225).max() < 0.01 and np.abs(xy[:, 1]).max() < 0.01
    # weight 0, and a single goal per scene, sample as without the block
    zero = draw_goals(model, scenes[:5], 2, solver, {**opts, "repulsion": {**block, "weight": 0.0}}, seed=1).positions
    none = draw_goals(model, scenes[:5], 2, solver, opts, seed=1).positions
    assert all(np.array_equal(a, b) for a, b in zip(zero, none))
    one = draw_goals(model, scenes[:5], 1, solver, {**opts, "repulsion": block}, seed=1).positions
    alone = draw_goals(model, scenes[:5], 1, solver, opts, seed=1).positions
    assert all(np.array_equal(a, b) for a, b in zip(one, alone))
