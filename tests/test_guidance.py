"""Collision guidance: the projection of the denoised layout, its schedule, and guided sampling
with every registered solver against a score whose unguided samples overlap."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_diffusion import sampler_block, upright
from torch import nn

from lvdiffusor.diffusion import SOLVERS, VESDE, draw_goals, pad_scenes
from lvdiffusor.diffusion.guidance import CollisionGuidance, stacking_matrix, support_matrix
from lvdiffusor.diffusion.model import GoalModel
from lvdiffusor.diffusion.sampler_config import GuidanceConfig, GuidanceConfigError
from lvdiffusor.functional import has_collision, out_of_workspace
from lvdiffusor.scene import Scene, SceneObject, Workspace

CATEGORIES = ["plate", "fork", "cup", "saucer"]
WS = Workspace(0.9, 0.6)
HALF = [0.45, 0.3]
CFG = GuidanceConfig(weight=1.0, sigma_start=0.3, sigma_full=0.05, iterations=4, tolerance=0.0, clearance=0.002, inset=0.001,
                     support=False)


def _batch(scene: Scene):
    return pad_scenes([scene], CATEGORIES, HALF, 8, require_positions=True, **upright(CATEGORIES))


def _project(scene: Scene, cfg: GuidanceConfig = CFG, stacking: dict | None = None) -> np.ndarray:
    batch = _batch(scene)
    g = CollisionGuidance(cfg, batch, HALF, stacking_matrix(CATEGORIES, stacking or {}),
                          support_matrix(CATEGORIES, stacking or {}))
    out = g.project(batch.x, torch.tensor([cfg.weight]))
    return out[0].numpy() * np.array(HALF)


def test_one_step_separates_an_isolated_pair_by_the_clearance():
    # plate (0.26 wide) and fork (0.03) overlap by 2 cm along x, and by much more along y
    scene = Scene("s", [SceneObject("plate", 0.26, 0.26, 0.0, 0.0), SceneObject("fork", 0.03, 0.18, -0.125, 0.0)])
    xy = _project(scene, GuidanceConfig(**{**CFG.model_dump(), "iterations": 1}))
    gap = (xy[0, 0] - 0.13) - (xy[1, 0] + 0.015)
    assert gap == pytest.approx(0.002, abs=1e-5)
    assert xy[0, 0] - 0.0 == pytest.approx(0.0 - xy[1, 0] - 0.125, abs=1e-6)  # both moved half
    assert xy[:, 1] == pytest.approx([0.0, 0.0])
    assert not has_collision(scene.with_positions(xy), _domain_stub())


def test_stacking_pairs_are_left_on_each_other():
    scene = Scene("s", [SceneObject("cup", 0.11, 0.08, 0.2, 0.1), SceneObject("saucer", 0.14, 0.14, 0.2, 0.1)])
    assert _project(scene, stacking={"cup": "saucer"}) == pytest.approx(scene.positions())
    moved = _project(scene)  # not a stacking pair: pushed apart
    assert np.abs(moved - scene.positions()).max() > 0.05


SUPPORT = GuidanceConfig(**{**CFG.model_dump(), "support": True, "iterations": 1})


def test_a_cup_on_the_saucers_rim_is_pulled_onto_it_and_one_beside_it_is_left_alone():
    # saucer 0.14 wide at the origin: its centre region (less the 2 mm clearance) is |x| <= 0.068.
    # The cup (0.11 x 0.08) at x = 0.1 overlaps the saucer, its centre 3.2 cm past that region.
    rim = Scene("rim", [SceneObject("cup", 0.11, 0.08, 0.1, 0.0), SceneObject("saucer", 0.14, 0.14, 0.0, 0.0)])
    xy = _project(rim, SUPPORT, stacking={"cup": "saucer"})
    assert xy[0, 0] - xy[1, 0] == pytest.approx(0.068, abs=1e-6)  # one step at weight 1: exactly on the edge of the region
    assert xy[0, 0] == pytest.approx(0.1 - 0.016, abs=1e-6) and xy[1, 0] == pytest.approx(0.016, abs=1e-6)  # half each
    assert xy[:, 1] == pytest.approx([0.0, 0.0])
    # without the support term the pair is exempt and nothing moves
    assert _project(rim, stacking={"cup": "saucer"}) == pytest.approx(rim.positions())
    # a cup beside the saucer, not touching it (gap 1 cm), stays where it is
    beside = Scene("beside", [SceneObject("cup", 0.11, 0.08, 0.135, 0.0), SceneObject("saucer", 0.14, 0.14, 0.0, 0.0)])
    assert _project(beside, SUPPORT, stacking={"cup": "saucer"}) == pytest.approx(beside.positions())
    # the saucer does not stand on the cup: with the pair reversed in `stacking`, the saucer's centre is pulled into the cup's box
    cup_on = _project(rim, SUPPORT, stacking={"saucer": "cup"})
    assert cup_on[1, 0] - cup_on[0, 0] == pytest.approx(-(0.055 - 0.002), abs=1e-6)


def test_with_two_saucers_the_cup_goes_onto_the_nearest_one_it_touches():
    scene = Scene("two", [SceneObject("cup", 0.11, 0.08, 0.09, 0.0), SceneObject("saucer", 0.14, 0.14, 0.0, 0.0),
                          SceneObject("saucer", 0.14, 0.14, 0.2, 0.0)])
    xy = _project(scene, GuidanceConfig(**{**SUPPORT.model_dump(), "iterations": 8}), stacking={"cup": "saucer"})
    on_first = abs(xy[0, 0] - xy[1, 0]) <= 0.068 + 1e-6 and abs(xy[0, 1] - xy[1, 1]) <= 0.068 + 1e-6
    assert on_first and abs(xy[0, 0] - xy[2, 0]) > 0.07


def test_coincident_boxes_are_pushed_apart_not_together():
    scene = Scene("s", [SceneObject("fork", 0.03, 0.18, 0.1, 0.0), SceneObject("fork", 0.03, 0.18, 0.1, 0.0)])
    xy = _project(scene)
    assert abs(xy[0, 0] - xy[1, 0]) >= 0.03 + 0.002 - 1e-6


def test_a_box_past_the_edge_comes_back_inside():
    scene = Scene("s", [SceneObject("plate", 0.26, 0.26, 0.40, -0.25)])
    xy = _project(scene)
    assert xy[0] == pytest.approx([0.45 - 0.13 - 0.001, -0.3 + 0.13 + 0.001], abs=1e-5)


def test_a_batch_projects_each_scene_as_if_alone_while_settled_ones_leave_the_loop():
    """Scenes that settle early (apart, inside) leave the iterations; the others go on. Each
    scene's result equals projecting it alone, and one step at a time, `iterations` times."""
    rng = np.random.default_rng(3)
    scenes = [Scene("apart", [SceneObject("plate", 0.26, 0.26, -0.2, 0.0), SceneObject("fork", 0.03, 0.18, 0.2, 0.0)])]
    for k in range(6):  # overlapping piles, some past the edge
        scenes.append(Scene(f"pile{k}", [SceneObject(c, 0.05 + 0.2 * rng.random(), 0.05 + 0.2 * rng.random(),
                                                     *(rng.normal(0, 0.04, 2) + [0.3 * (k % 2), 0])) for c in CATEGORIES]))
    cfg = GuidanceConfig(**{**CFG.model_dump(), "iterations": 12})
    batch = pad_scenes(scenes, CATEGORIES, HALF, 8, require_positions=True, **upright(CATEGORIES))
    g = CollisionGuidance(cfg, batch, HALF, stacking_matrix(CATEGORIES, {}))
    together = g.project(batch.x.clone(), torch.full((len(scenes),), 0.7)).numpy() * np.array(HALF)
    one = GuidanceConfig(**{**cfg.model_dump(), "iterations": 1, "weight": 0.7})
    still_moving = 0
    for i, scene in enumerate(scenes):
        alone = _project(scene, GuidanceConfig(**{**cfg.model_dump(), "weight": 0.7}))
        n = len(scene.objects)
        assert together[i, :n] == pytest.approx(alone, abs=1e-9), scene.id
        stepped = [scene.positions()]
        for _ in range(cfg.iterations):
            stepped.append(_project(scene.with_positions(stepped[-1]), one))
        assert together[i, :n] == pytest.approx(stepped[-1], abs=1e-5), scene.id
        still_moving += bool(np.abs(stepped[-1] - stepped[-2]).max() > 0)
    assert together[0, :2] == pytest.approx(scenes[0].positions())  # apart and inside: unmoved from the first step
    assert still_moving >= 1  # and some scene was still moving at the last step


def test_with_support_a_batch_of_scenes_with_and_without_a_cup_projects_each_as_if_alone():
    """The support term is computed only for the scenes that hold an (object, support) pair; the
    others, and the scenes that settle early, must come out as they would alone."""
    rng = np.random.default_rng(7)
    scenes = []
    for k in range(8):
        objs = [SceneObject("plate", 0.26, 0.26, *rng.normal(0, 0.05, 2)),
                SceneObject("fork", 0.03, 0.18, *rng.normal(-0.12, 0.03, 2))]
        if k % 3 != 2:  # most with a cup near (on the rim of, or off) its saucer
            sx, sy = rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2)
            objs += [SceneObject("saucer", 0.14, 0.14, sx, sy), SceneObject("cup", 0.11, 0.08, sx + rng.normal(0, 0.07), sy)]
        scenes.append(Scene(f"s{k}", objs))
    stacking = {"cup": "saucer"}
    cfg = GuidanceConfig(**{**SUPPORT.model_dump(), "iterations": 10})
    batch = pad_scenes(scenes, CATEGORIES, HALF, 8, require_positions=True, **upright(CATEGORIES))
    g = CollisionGuidance(cfg, batch, HALF, stacking_matrix(CATEGORIES, stacking), support_matrix(CATEGORIES, stacking))
    together = g.project(batch.x.clone(), torch.full((len(scenes),), 1.0)).numpy() * np.array(HALF)
    pulled = 0
    for i, scene in enumerate(scenes):
        alone = _project(scene, cfg, stacking=stacking)
        assert together[i, :len(scene)] == pytest.approx(alone, abs=1e-9), scene.id
        pulled += len(scene) == 4 and bool(np.abs(alone[3] - scene.positions()[3]).max() > 1e-4)
    assert pulled >= 2  # the term acted in some scenes


def test_the_weight_ramps_from_sigma_start_to_sigma_full():
    g = CollisionGuidance(CFG, _batch(Scene("s", [SceneObject("plate", 0.26, 0.26, 0, 0)])), HALF,
                          stacking_matrix(CATEGORIES, {}))
    w = g.weight(torch.tensor([1.0, 0.3, 0.12, 0.05, 0.01]))
    assert w[0] == 0 and w[1] == 0 and 0 < w[2] < 1 and w[3] == pytest.approx(1.0) and w[4] == pytest.approx(1.0)


def test_weight_zero_or_no_block_means_unguided_and_bad_values_are_named():
    assert GuidanceConfig.from_mapping(None) is None
    assert GuidanceConfig.from_mapping({**CFG.model_dump(), "weight": 0.0}) is None
    with pytest.raises(GuidanceConfigError, match=r"sampler\.guidance\.iterations"):
        GuidanceConfig.from_mapping({**CFG.model_dump(), "iterations": 0})
    with pytest.raises(GuidanceConfigError, match="sigma_full"):
        GuidanceConfig.from_mapping({**CFG.model_dump(), "sigma_full": 0.5})
    with pytest.raises(GuidanceConfigError, match="strength"):
        GuidanceConfig.from_mapping({**CFG.model_dump(), "strength": 1.0})


class _PointMass(nn.Module):
    """The exact score of a point mass at `target` blurred by the SDE: (target - x) / sigma^2."""

    def __init__(self, target: torch.Tensor, sde: VESDE):
        super().__init__()
        self.target, self.sde = target, sde

    def forward(self, x, t, sizes, categories, mask):
        sigma = self.sde.sigma(t)[:, None, None]
        return (self.target[: x.shape[1]] - x) / sigma**2 * mask[..., None]


def _domain_stub():
    class D:  # what has_collision and out_of_workspace read of a domain
        stacking = {"cup": "saucer"}
        ws = WS
    return D()


@pytest.mark.parametrize("solver", sorted(SOLVERS))
def test_every_solver_samples_collision_free_goals_when_guided(solver):
    # The unguided ODE carries every sample to the target, where the fork lies 2 cm inside the
    # plate and the cup half off the table's right edge; guided, none of that survives.
    scene = Scene("q", [SceneObject("plate", 0.26, 0.26), SceneObject("fork", 0.03, 0.18),
                        SceneObject("cup", 0.11, 0.08)])
    target_m = np.array([[0.0, 0.0], [-0.125, 0.0], [0.44, 0.2]])
    sde = VESDE(sigma_min=0.01, sigma_max=5.0)
    target = torch.tensor(target_m / np.array(HALF), dtype=torch.float32)
    model = GoalModel(_PointMass(target, sde), sde, "t", CATEGORIES, WS, 8, {"eps": 1e-3, "orientation": "none"},
                      {"cup": "saucer"}, torch.device("cpu"))
    opts = sampler_block(solver, **{"rk45": {"rtol": 1e-4, "atol": 1e-4}}.get(solver, {}))
    plain = draw_goals(model, [scene], 4, solver, opts, seed=0).positions[0]
    guided = draw_goals(model, [scene], 4, solver, {**opts, "guidance": CFG.model_dump()}, seed=0).positions[0]
    d = _domain_stub()
    # goals are clipped into the workspace after sampling, but clipping cannot undo the overlap
    assert all(has_collision(scene.with_positions(xy), d) for xy in plain)
    for xy in guided:
        layout = scene.with_positions(xy)
        assert not has_collision(layout, d) and not out_of_workspace(layout, d), solver
        assert np.abs(xy - target_m).max() < 0.06  # moved out of the way, not scattered


def test_turned_boxes_with_supports_project_alike_in_numpy_and_in_torch(monkeypatch):
    """The support term on a model with yaws: a small batch (numpy, separating_axes.DensePairs) and
    the same batch forced down the torch loop pull a cup on a saucer's rim onto it alike, with two
    saucers in one scene and a fork crossing the plate in another."""
    from lvdiffusor.diffusion import separating_axes

    orders = [0, 2, 1, 0]  # plate full, fork pi, cup none, saucer full
    scenes = [Scene("rim", [SceneObject("cup", 0.11, 0.08, 0.1, 0.0, yaw=0.4), SceneObject("saucer", 0.14, 0.14, 0.0, 0.0),
                            SceneObject("saucer", 0.14, 0.14, 0.24, 0.02)]),
              Scene("fork", [SceneObject("plate", 0.26, 0.26, 0.0, 0.0), SceneObject("fork", 0.03, 0.18, 0.1, 0.0, yaw=0.5),
                             SceneObject("cup", 0.11, 0.08, -0.3, 0.1, yaw=2.0)])]
    batch = pad_scenes(scenes, CATEGORIES, HALF, 4, True, orientation="embedded", orders=orders)
    stacking = {"cup": "saucer"}

    def projected(dense_pairs: int) -> torch.Tensor:
        monkeypatch.setattr(separating_axes, "DENSE_PAIRS", dense_pairs)
        g = CollisionGuidance(SUPPORT, batch, HALF, stacking_matrix(CATEGORIES, stacking), support_matrix(CATEGORIES, stacking))
        return g.project(batch.x.clone(), torch.tensor([1.0, 1.0]))

    small, large = projected(10**6), projected(0)
    assert torch.allclose(small, large, atol=2e-6, rtol=0)
    xy = small[0, :, :2].numpy() * np.array(HALF)
    assert abs(xy[0, 0] - xy[1, 0]) < abs(0.1 - 0.0) - 0.01  # the cup came onto its nearest saucer
