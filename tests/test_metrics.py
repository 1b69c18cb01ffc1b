"""The evaluation metrics on hand-made layouts whose answers are known exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lvdiffusor.evaluation.metrics import (
    KLConfig,
    MetricError,
    as_poses,
    collision_rate,
    coverage_score,
    functional_accuracy,
    kde_on_grid,
    kl_divergence,
    marginal_kl,
    goal_scenes,
    goal_scores,
    matching_distance,
    matching_distances,
    mean_goal_distance,
    out_of_workspace_rate,
    pair_name,
    relative_grid,
    relative_positions,
    summarise,
)
from lvdiffusor.scene import Scene, SceneObject

PLATE = (0.26, 0.26)
FORK = (0.03, 0.18)
KNIFE = (0.02, 0.21)


def obj(category, size, x, y):
    return SceneObject(category, size[0], size[1], x, y)


def setting(plate=(0.0, 0.0), fork=(-0.2, 0.0), knife=(0.2, 0.0), extra=()):
    objs = [obj("plate", PLATE, *plate), obj("fork", FORK, *fork), obj("knife", KNIFE, *knife)]
    return Scene("s", objs + list(extra))


def two_forks():
    return Scene("two-forks", [
        obj("plate", PLATE, 0.0, 0.0),
        obj("fork", FORK, -0.2, 0.0),
        obj("fork", FORK, -0.3, 0.0),
        obj("knife", KNIFE, 0.2, 0.0),
    ])


# ---------------------------------------------------------------- coverage score


def test_same_category_swap_costs_nothing():
    gt = two_forks()
    swapped = gt.positions()[[0, 2, 1, 3]]
    assert matching_distance(gt, swapped) == 0.0


def test_different_categories_never_swap():
    gt = setting()
    # Fork and knife exchanged: 0.4 m each way, squared and summed.
    xy = gt.positions()[[0, 2, 1]]
    assert matching_distance(gt, xy) == pytest.approx(2 * 0.4**2, abs=1e-15)


def test_coverage_is_the_minimum_over_samples():
    gt = two_forks()
    truth = gt.positions()
    shifted = truth + np.array([0.05, 0.0])  # every object 5 cm right: 4 * 0.0025
    knife_off = truth.copy()
    knife_off[3] += (0.03, 0.04)  # a 3-4-5 triangle: 0.05^2
    swapped_and_off = knife_off[[0, 2, 1, 3]]  # the swap must not add to the cost
    samples = np.stack([shifted, swapped_and_off])
    assert coverage_score(gt, samples) == pytest.approx(0.0025, abs=1e-15)
    assert coverage_score(gt, shifted[None]) == pytest.approx(0.01, abs=1e-15)
    # A single goal's expected error: the mean, not the min, of the two distances.
    assert mean_goal_distance(gt, samples) == pytest.approx((0.01 + 0.0025) / 2, abs=1e-15)


def test_coverage_rejects_goals_of_the_wrong_shape():
    gt = setting()
    with pytest.raises(MetricError, match="scene s"):
        coverage_score(gt, np.zeros((2, 4, 2)))
    with pytest.raises(MetricError, match="scene s"):
        coverage_score(gt, np.zeros((0, 3, 2)))


def _one_goal_distance(gt: Scene, xy: np.ndarray) -> float:
    """The matching distance as it was computed before matching_distances, one goal at a time: a
    Hungarian matching per category, its cost summed in the categories' order."""
    from scipy.optimize import linear_sum_assignment

    truth, total = gt.positions(), 0.0
    for category in dict.fromkeys(gt.categories):
        idx = gt.of_category(category)
        cost = np.sum((truth[idx][:, None, :] - xy[idx][None, :, :]) ** 2, axis=-1)
        rows, cols = linear_sum_assignment(cost)
        total += float(cost[rows, cols].sum())
    return total


def test_all_samples_at_once_equal_each_sample_alone_to_the_bit():
    """matching_distances does the one-object categories for every sample at once: the same sums
    in the same order as one goal at a time, so the scores of every run stay what they were."""
    rng = np.random.default_rng(5)
    cats = ["plate", "fork", "fork", "knife", "glass", "cup", "cup", "cup"]
    for _ in range(50):
        n = int(rng.integers(1, len(cats) + 1))
        gt = Scene("r", [obj(c, PLATE, *rng.uniform(-0.4, 0.4, 2)) for c in rng.permutation(cats)[:n]])
        samples = rng.uniform(-0.45, 0.45, (int(rng.integers(1, 12)), n, 2))
        one_by_one = [_one_goal_distance(gt, s) for s in samples]
        assert [matching_distance(gt, s) for s in samples] == one_by_one
        assert matching_distances(gt, samples).tolist() == one_by_one
        assert goal_scores(gt, samples) == (min(one_by_one), float(np.mean(one_by_one)))
    with pytest.raises(MetricError, match=r"scene s: goals have shape \(4, 2\), expected \(3, 2\)"):
        matching_distances(setting(), np.zeros((2, 4, 2)))


def test_summarise_gives_population_mean_and_std():
    assert summarise([1.0, 3.0]) == {"mean": 2.0, "std": 1.0}


# ---------------------------------------------------------------- marginal KL

CFG = KLConfig(grid_size=96, bandwidth="scott", min_std=0.005, floor=1e-6)


def cloud(centre=(-0.2, 0.0), spread=0.02):
    """A 5 x 5 grid of offsets around `centre`: a deterministic, non-degenerate set."""
    g = np.linspace(-spread, spread, 5)
    xx, yy = np.meshgrid(g, g)
    return np.column_stack([xx.ravel(), yy.ravel()]) + np.asarray(centre)


def test_kl_of_discrete_distributions_is_exact():
    p = np.array([0.5, 0.5])
    q = np.array([0.25, 0.75])
    assert kl_divergence(p, q) == pytest.approx(0.5 * math.log(2) + 0.5 * math.log(2 / 3), abs=1e-15)
    assert kl_divergence(p, p) == 0.0


def test_kl_of_identical_sets_is_zero(dinner):
    offsets = cloud()
    assert marginal_kl(offsets, offsets.copy(), dinner, CFG) == pytest.approx(0.0, abs=1e-12)


def test_kl_grows_with_the_shift(dinner):
    test = cloud()
    kls = [marginal_kl(test, test + (dx, 0.0), dinner, CFG) for dx in (0.005, 0.02, 0.05, 0.2)]
    assert kls[0] > 0
    assert kls == sorted(kls) and len(set(kls)) == 4
    # About the origin the grid is symmetric, so a shift left and one right by as much are
    # mirror images and equally far from the test set.
    centred = cloud(centre=(0.0, 0.0))
    left = marginal_kl(centred, centred - (0.05, 0.0), dinner, CFG)
    right = marginal_kl(centred, centred + (0.05, 0.0), dinner, CFG)
    assert left == pytest.approx(right, rel=1e-9)


def test_kl_is_not_symmetric_in_spread(dinner):
    # KL(test || wide) stays finite and smaller than KL(test || a tight set elsewhere).
    test = cloud()
    wide = cloud(spread=0.2)
    far = cloud(centre=(0.2, 0.0))
    assert 0 < marginal_kl(test, wide, dinner, CFG) < marginal_kl(test, far, dinner, CFG)


def test_constant_offsets_still_have_a_density(dinner):
    # A rule-based layout can put the fork exactly 0.2 m left of the plate every time.
    constant = np.tile([-0.2, 0.0], (30, 1))
    assert marginal_kl(constant, constant, dinner, CFG) == pytest.approx(0.0, abs=1e-12)
    assert math.isfinite(marginal_kl(constant, cloud(), dinner, CFG))


def test_kl_is_undefined_with_fewer_than_three_offsets(dinner):
    assert marginal_kl(cloud(), cloud()[:2], dinner, CFG) is None
    with pytest.raises(MetricError):
        kde_on_grid(cloud()[:2], relative_grid(dinner, 8), CFG)


def test_grid_spans_every_offset_and_probabilities_sum_to_one(dinner):
    grid = relative_grid(dinner, 5)
    assert grid.shape == (2, 25)
    assert grid[0].min() == -0.9 and grid[0].max() == 0.9
    assert grid[1].min() == -0.6 and grid[1].max() == 0.6
    p = kde_on_grid(cloud(), relative_grid(dinner, 32), CFG)
    assert p.sum() == pytest.approx(1.0, abs=1e-12)
    assert p.min() > 0  # the floor


def test_a_density_is_computed_once_and_is_the_same_as_computed_afresh(dinner, monkeypatch):
    from lvdiffusor.evaluation import metrics

    grid = relative_grid(dinner, 32)
    first = kde_on_grid(cloud(), grid, CFG)
    calls = []
    real = metrics._RegularisedKDE.__init__  # one KDE made per density computed
    monkeypatch.setattr(metrics._RegularisedKDE, "__init__", lambda self, *a: calls.append(1) or real(self, *a))
    again = kde_on_grid(cloud().copy(), grid, CFG)  # equal offsets in another array: from the cache
    assert calls == [] and np.array_equal(first, again)
    raw = kde_on_grid(cloud(), grid, KLConfig(CFG.grid_size, CFG.bandwidth, CFG.min_std, 0.0))  # floor apart: cached too
    assert calls == [] and raw.min() < first.min()
    moved = cloud() + 1e-9  # other offsets: computed
    kde_on_grid(moved, grid, CFG)
    assert calls == [1]
    metrics._DENSITIES.clear()
    fresh = kde_on_grid(cloud(), grid, CFG)
    assert np.array_equal(first, fresh)
    cached = metrics._grid_density(cloud(), grid, CFG.bandwidth, CFG.min_std)
    with pytest.raises(ValueError):
        cached[0] = 1.0  # read-only: a caller cannot change what the next one gets


def test_relative_positions_take_every_instance_against_the_first_anchor():
    offsets = relative_positions([two_forks(), setting(plate=(0.1, 0.05))], "plate", "fork")
    expected = [[-0.2, 0.0], [-0.3, 0.0], [-0.3, -0.05]]
    np.testing.assert_allclose(offsets, expected, atol=1e-12)
    assert relative_positions([setting()], "plate", "spoon").shape == (0, 2)
    assert pair_name("plate", "fork") == "Plate2Fork"


# ---------------------------------------------------------------- layout checks


def test_functional_accuracy_follows_handedness(dinner, dinner_left):
    right = setting()
    mirrored = setting(fork=(0.2, 0.0), knife=(-0.2, 0.0))
    layouts = [right, right, right, mirrored]
    assert functional_accuracy(layouts, dinner) == 0.75
    assert functional_accuracy(layouts, dinner_left) == 0.25


def test_collision_rate_allows_stacking(dinner):
    saucer = obj("saucer", (0.14, 0.14), 0.3, 0.2)
    cup_on_saucer = obj("cup", (0.11, 0.08), 0.3, 0.2)
    stacked = setting(extra=[saucer, cup_on_saucer])
    knife_on_plate = setting(knife=(0.1, 0.0))  # plate spans x < 0.13, knife from 0.09
    assert collision_rate([stacked, setting()], dinner) == 0.0
    assert collision_rate([stacked, knife_on_plate, setting(), setting()], dinner) == 0.25


def test_out_of_workspace_rate_counts_boxes_over_the_edge(dinner):
    inside = setting(knife=(0.44, 0.0))  # right edge exactly at 0.45
    outside = setting(knife=(0.445, 0.0))
    below = setting(fork=(-0.2, -0.21))  # bottom edge exactly at -0.30: inside
    off_far = setting(fork=(-0.2, 0.22))  # top edge at 0.31 > 0.30
    assert out_of_workspace_rate([inside, outside, below, off_far], dinner) == 0.5
    with pytest.raises(MetricError):
        out_of_workspace_rate([], dinner)


def test_kl_config_comes_from_params(params):
    from lvdiffusor.config import to_dict

    cfg = KLConfig.from_params(to_dict(params.eval.kl))
    assert cfg.grid_size >= 64 and cfg.min_std > 0 and 0 < cfg.floor < 1e-3
    assert cfg.bandwidth in ("scott", "silverman") or float(cfg.bandwidth) > 0




_KDE_CASES = {
    "cluster": lambda rng: rng.normal([0.2, 0.05], [0.03, 0.02], size=(900, 2)),
    "correlated": lambda rng: rng.multivariate_normal([0.0, 0.0], [[1.0, 0.99], [0.99, 1.0]], size=1500) * 0.03,
    "on a line": lambda rng: np.c_[np.linspace(0.1, 0.3, 300), np.linspace(0.05, 0.15, 300)],
    "one point": lambda rng: np.tile([0.1, -0.07], (40, 1)),
    # offsets of two objects in one workspace never leave the grid
    "at the edge": lambda rng: np.clip(rng.normal([0.88, -0.59], 0.02, size=(400, 2)), [-0.9, -0.6], [0.9, 0.6]),
}


@pytest.mark.parametrize("min_std", [0.002, 0.005, 0.01])
@pytest.mark.parametrize("case", sorted(_KDE_CASES))
def test_the_windowed_kde_gives_scipys_density(case, min_std, dinner):
    # Summing each kernel over its window only must give what scipy gives summing every pair.
    from lvdiffusor.evaluation.metrics import _RegularisedKDE, _windowed_density

    data = _KDE_CASES[case](np.random.default_rng(7))
    kde = _RegularisedKDE(data.T, "scott", min_std)
    grid = relative_grid(dinner, 128)
    got = _windowed_density(kde, grid)
    assert got is not None, "these kernels are narrow against the workspace: windows must be used"
    ref = kde(grid)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * ref.max())
    np.testing.assert_allclose(got.sum(), ref.sum(), rtol=1e-12)


def test_the_kde_falls_back_to_every_pair_where_windows_are_not_sure(dinner):
    from lvdiffusor.evaluation.metrics import _RegularisedKDE, _windowed_density

    grid = relative_grid(dinner, 128)
    # kernels as wide as the grid: the windows would cover all of it
    wide = _RegularisedKDE(np.random.default_rng(1).uniform(-0.6, 0.6, size=(500, 2)).T, "scott", 0.005)
    # a kernel far narrower than the spacing (14 x 9 mm), midway between grid points: its nearest is far
    narrow = _RegularisedKDE(np.zeros((2, 30)), "scott", 0.0005)
    # a grid that relative_grid does not make
    shuffled = grid[:, np.random.default_rng(2).permutation(grid.shape[1])]
    cluster = _RegularisedKDE(np.random.default_rng(3).normal(0.1, 0.02, size=(200, 2)).T, "scott", 0.005)
    assert _windowed_density(wide, grid) is None
    assert _windowed_density(narrow, grid) is None
    assert _windowed_density(cluster, shuffled) is None
    assert _windowed_density(cluster, grid) is not None
    # and kde_on_grid still gives scipy's density there
    cfg = KLConfig(grid_size=128, bandwidth="scott", min_std=0.0005, floor=0.0)
    ref = narrow(grid)
    np.testing.assert_allclose(kde_on_grid(np.zeros((30, 2)), grid, cfg), ref / ref.sum(), rtol=1e-12)


def test_bench_kde_prints_both_timings_and_their_agreement(capsys):
    # a smoke test of `lvd bench kde` (one round, not a timing): every case either uses the
    # windows, with a difference from scipy at rounding, or says it does not
    import re

    from lvdiffusor.cli import main

    assert main(["bench", "kde", "--rounds", "1", "--grid-size", "64"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "KDE on a 64x64 grid, median of 1 rounds each" and len(lines) == 13
    windowed = [float(m.group(1)) for line in lines[1:] if (m := re.search(r"largest difference (\S+) of the peak", line))]
    # the 2 mm kernels of near-constant offsets are narrow against this coarser grid's 29 mm spacing
    assert sum(line.endswith("windows not used") for line in lines[1:]) == 12 - len(windowed) <= 2
    assert max(windowed) < 1e-12


def test_a_kernel_beyond_the_grids_edge_is_summed_over_every_pair(dinner):
    # Its window's padding lies near it, but the grid itself is far: the windows are not sure there
    from lvdiffusor.evaluation.metrics import _RegularisedKDE, _windowed_density

    far = _RegularisedKDE(np.random.default_rng(4).normal([0.99, 0.0], 0.004, size=(100, 2)).T, "scott", 0.002)
    assert _windowed_density(far, relative_grid(dinner, 128)) is None


def test_goals_read_back_from_their_table_in_scene_order_and_bad_tables_are_named():
    from types import SimpleNamespace

    from lvdiffusor.evaluation.scoring import goals_frame, goals_from_frame

    rng = np.random.default_rng(2)
    scenes = [setting(), two_forks(), Scene("third", [obj("plate", PLATE, 0.0, 0.0)])]
    goals = {m: [rng.uniform(-0.4, 0.4, (int(rng.integers(1, 5)), len(s), 3)) for s in scenes] for m in ("ours", "lookup")}
    df = goals_frame({"pipeline": SimpleNamespace(scenes=scenes, goals=goals)})
    shuffled = df.sample(frac=1.0, random_state=0)  # the rows in any order
    back = goals_from_frame(shuffled, {"pipeline": scenes})["pipeline"]
    assert all(np.array_equal(a, b) for m in goals for a, b in zip(goals[m], back[m]))
    with pytest.raises(MetricError, match="method ours: no goals for scene two-forks"):
        goals_from_frame(df[~((df.method == "ours") & (df.scene_id == "two-forks"))], {"pipeline": scenes})
    with pytest.raises(MetricError, match=r"method lookup: scene s: \d+ goal rows, expected \d+ samples x 3 objects"):
        goals_from_frame(df.drop(df.index[(df.method == "lookup") & (df.scene_id == "s")][:1]), {"pipeline": scenes})
    with pytest.raises(MetricError, match="test set 'val'"):
        goals_from_frame(df.assign(test_set="val"), {"pipeline": scenes})


def test_goals_are_poses_whose_yaw_the_rates_use_and_the_coverage_does_not(dinner):
    """A goal is (x, y, yaw) per object: a knife laid flat across the plate's edge collides as
    turned and not upright, while the coverage (the paper's, of positions) is the same."""
    from lvdiffusor.evaluation.scoring import score_goals

    scene = Scene("s", [obj("plate", PLATE, 0.0, 0.0), obj("knife", (0.02, 0.21), 0.2, 0.0)])
    upright = as_poses(scene.positions()[None], 0.0)
    across = as_poses(scene.positions()[None], [[0.0, math.pi / 2]])
    a = score_goals([scene], [upright], dinner, 0.0, {})
    b = score_goals([scene], [across], dinner, 0.0, {})
    assert a.rates["collision_rate"] == 0.0 and b.rates["collision_rate"] == 1.0
    assert a.coverage == b.coverage == [0.0]
    assert [o.yaw for o in goal_scenes(scene, across)[0].objects] == [0.0, math.pi / 2]
