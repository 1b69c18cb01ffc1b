"""SE(2) coverage and orientation accuracy (lvdiffusor.evaluation.orientation)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lvdiffusor.evaluation.metrics import MetricError, matching_distances
from lvdiffusor.evaluation.orientation import (
    LAMBDA,
    closest_goal_yaw_errors,
    merge_errors,
    orientation_summary,
    pose_matching,
    se2_coverage_score,
)
from lvdiffusor.scene import Scene, SceneObject


def _table(rng) -> Scene:
    objs = [SceneObject("plate", 0.26, 0.26, 0.0, 0.0),
            SceneObject("fork", 0.02, 0.19, -0.2, 0.0, yaw=0.05),
            SceneObject("fork", 0.02, 0.17, -0.25, 0.01, yaw=-0.02),
            SceneObject("knife", 0.02, 0.22, 0.2, 0.0, yaw=0.03),
            SceneObject("cup", 0.11, 0.08, 0.3, 0.2, yaw=0.4)]
    jitter = rng.normal(0, 0.02, (len(objs), 2))
    return Scene("t", [o.moved(o.x + dx, o.y + dy) for o, (dx, dy) in zip(objs, jitter)])


def test_at_the_test_yaws_it_is_the_position_only_matching(dinner):
    """With lambda 0 any yaws score the position-only matching distance; goals that copy the test
    yaws score it too where objects of one category share a yaw, and no less where they do not
    (two forks swapped by the matching pay for their yaws)."""
    from dataclasses import replace

    rng = np.random.default_rng(0)
    gt = _table(rng)
    xy = gt.positions()[None] + rng.normal(0, 0.05, (16, len(gt), 2))
    want = matching_distances(gt, xy)
    same = np.tile(gt.yaws(), (16, 1))
    wild = rng.uniform(-math.pi, math.pi, same.shape)
    assert np.allclose(pose_matching(gt, xy, wild, dinner, lam=0.0)[0], want, atol=1e-12)
    assert np.all(pose_matching(gt, xy, same, dinner)[0] >= want - 1e-12)
    level = Scene("t", [replace(o, yaw=0.05) if o.category == "fork" else o for o in gt.objects])
    same = np.tile(level.yaws(), (16, 1))
    assert np.allclose(pose_matching(level, xy, same, dinner)[0], want, atol=1e-12)


def test_yaw_costs_lambda_times_the_squared_turn_modulo_the_symmetry(dinner):
    """A knife turned end for end and a plate turned anyhow cost nothing; a cup turned half way
    costs lambda pi^2; 10 degrees of a knife cost what 2 cm cost."""
    gt = _table(np.random.default_rng(1))
    xy = gt.positions()[None]
    yaw = gt.yaws()[None].copy()
    knife, plate, cup = 3, 0, 4
    yaw[0, knife] += math.pi
    yaw[0, plate] += 1.234
    assert se2_coverage_score(gt, xy, yaw, dinner) == pytest.approx(0.0, abs=1e-12)
    yaw[0, cup] += math.pi
    assert se2_coverage_score(gt, xy, yaw, dinner) == pytest.approx(LAMBDA * math.pi**2, rel=1e-9)
    yaw = gt.yaws()[None].copy()
    yaw[0, knife] += math.radians(10.0)
    assert se2_coverage_score(gt, xy, yaw, dinner) == pytest.approx(0.02**2, rel=1e-9)


def test_objects_of_one_category_are_matched_on_position_and_yaw(dinner):
    """Two forks at each other's place and yaw are a perfect goal, and the matching says which
    generated fork stands for which test fork."""
    gt = _table(np.random.default_rng(2))
    xy, yaw = gt.positions().copy(), gt.yaws().copy()
    xy[[1, 2]] = xy[[2, 1]]
    yaw[[1, 2]] = yaw[[2, 1]]
    totals, matched = pose_matching(gt, xy[None], yaw[None], dinner)
    assert totals[0] == pytest.approx(0.0, abs=1e-12)
    assert matched[0].tolist() == [0, 2, 1, 3, 4]


def test_the_closest_goal_gives_the_yaw_errors(dinner):
    """The goal closest in SE(2) is the one whose errors are reported, one per object that has a
    yaw (no plate), in radians."""
    gt = _table(np.random.default_rng(3))
    xy = np.stack([gt.positions(), gt.positions() + 0.1])
    yaw = np.stack([gt.yaws() + math.radians(4.0), gt.yaws()])
    errors = closest_goal_yaw_errors(gt, xy, yaw, dinner)
    assert set(errors) == {"fork", "knife", "cup"} and len(errors["fork"]) == 2
    assert all(e == pytest.approx(math.radians(4.0), abs=1e-9) for errs in errors.values() for e in errs)
    summary = orientation_summary(merge_errors([errors, {"knife": [math.radians(20.0)]}]))
    assert summary["knife"] == {"objects": 2, "median_deg": pytest.approx(12.0), "within_10deg": 0.5}
    assert summary["fork"]["within_10deg"] == 1.0


@pytest.mark.parametrize("xy_shape,yaw_shape,match", [
    ((2, 4, 2), (2, 4), "goal positions"),
    ((2, 5, 2), (2, 4), "goal yaws"),
    ((0, 5, 2), (0, 5), "goal positions"),
])
def test_goals_of_the_wrong_shape_name_the_scene(dinner, xy_shape, yaw_shape, match):
    gt = _table(np.random.default_rng(4))
    with pytest.raises(MetricError, match=f"scene t: expected .*{match}"):
        pose_matching(gt, np.zeros(xy_shape), np.zeros(yaw_shape), dinner)


def test_a_non_finite_yaw_is_named(dinner):
    gt = _table(np.random.default_rng(5))
    yaw = np.tile(gt.yaws(), (2, 1))
    yaw[1, 3] = np.nan
    with pytest.raises(MetricError, match="scene t: goals hold a non-finite position or yaw"):
        se2_coverage_score(gt, np.tile(gt.positions(), (2, 1, 1)), yaw, dinner)


def test_a_pairs_turn_has_the_shorter_period_of_its_symmetries(dinner, office):
    from lvdiffusor.evaluation.orientation import pair_period, relative_yaws

    assert pair_period(dinner, "fork", "knife") == pytest.approx(math.pi)
    assert pair_period(dinner, "knife", "cup") == pytest.approx(math.pi)
    assert pair_period(office, "keyboard", "mug") == pytest.approx(math.pi)
    assert pair_period(dinner, "plate", "fork") is None
    gt = _table(np.random.default_rng(6))
    turned = Scene("u", [o if o.category != "knife" else o.turned(o.yaw + math.pi + 0.1) for o in gt.objects])
    turns = relative_yaws([gt, turned], "fork", "knife", dinner)
    # the knife against the first fork; a half turn more is the same knife
    assert turns == pytest.approx([0.03 - 0.05, 0.03 + 0.1 - 0.05], abs=1e-12)
    assert relative_yaws([gt], "plate", "fork", dinner).size == 0


def test_relative_yaw_divergence_is_zero_for_the_same_turns_and_grows_with_a_shift():
    from lvdiffusor.evaluation.orientation import circular_density, relative_yaw_divergences

    rng = np.random.default_rng(7)
    test = rng.normal(0.0, math.radians(3.0), 200)
    same = relative_yaw_divergences(test, test.copy(), math.pi, 90, math.radians(4.0), 1e-9)
    assert same["kl"] == pytest.approx(0.0, abs=1e-12) and same["js"] == pytest.approx(0.0, abs=1e-12)
    near = relative_yaw_divergences(test, test + math.radians(5.0), math.pi, 90, math.radians(4.0), 1e-9)
    far = relative_yaw_divergences(test, test + math.radians(45.0), math.pi, 90, math.radians(4.0), 1e-9)
    assert 0 < near["kl"] < far["kl"] and 0 < near["js"] < far["js"] <= math.log(2) + 1e-12
    # on the circle: turns just either side of the seam are neighbours, not opposites
    seam = np.array([math.pi / 2 - 0.01, -math.pi / 2 + 0.01, math.pi / 2 - 0.02])
    d = circular_density(seam, math.pi, 90, math.radians(4.0))
    near_seam = np.r_[d[:5], d[-5:]].sum()  # within 10 degrees of the seam, either side
    assert d.sum() == pytest.approx(1.0) and near_seam > 0.9 and d[0] > 0.1 and d[-1] > 0.1 and d[45] < 1e-6
    assert relative_yaw_divergences(test[:2], test, math.pi, 90, 0.05, 1e-9) == {"kl": None, "js": None}


def test_every_method_gets_an_orientation_block_in_the_aggregate(dinner):
    """compare's aggregate scores each method's goals as poses: a method that copies the test yaws
    has no yaw error and a lower relative-yaw KL than one whose forks and knives lie 30 degrees off,
    whose error shows in the median, the share within 10 degrees and the SE(2) coverage, while
    its position-only coverage is the same."""
    from lvdiffusor.evaluation.aggregate import orientation_scores, _pair_turns
    from lvdiffusor.evaluation.metrics import KLConfig

    rng = np.random.default_rng(4)
    scenes = [Scene(f"s{k}", [o.turned(o.yaw + rng.normal(0, 0.05)) for o in _table(rng).objects]) for k in range(12)]
    cfg = KLConfig(grid_size=32, bandwidth="scott", min_std=0.005, floor=1e-6, yaw_bins=90, yaw_std_deg=5.0)

    def goals(turn: float) -> list[np.ndarray]:
        out = []
        for s in scenes:
            poses = np.column_stack([s.positions(), s.yaws()])[None].repeat(3, axis=0)
            poses[..., :2] += rng.normal(0, 0.01, poses[..., :2].shape)
            poses[:, 1:4, 2] += turn  # the forks and the knife
            out.append(poses)
        return out

    test = _pair_turns(scenes, dinner)
    exact = orientation_scores(scenes, [goals(0.0), goals(0.0)], dinner, test, cfg)
    off = orientation_scores(scenes, [goals(math.radians(30)), goals(math.radians(30))], dinner, test, cfg)
    assert exact["yaw"]["all"]["median_deg"] < 0.01 and exact["yaw"]["all"]["within_10deg"] == 1.0
    assert off["yaw"]["fork"]["median_deg"] == pytest.approx(30.0, abs=0.01)
    assert off["yaw"]["knife"]["within_10deg"] == 0.0 and off["yaw"]["cup"]["median_deg"] < 0.01
    # All 5 objects but the plate count: 4 of them per scene, 2 seeds pooled, 12 scenes.
    assert off["yaw"]["all"]["objects"] == 2 * 12 * 4
    assert off["se2_coverage"]["mean"] > exact["se2_coverage"]["mean"] + 3 * LAMBDA * math.radians(30) ** 2 * 0.9
    assert exact["kl"] == {} == off["js"]  # every pair of dinner's kl_pairs holds the round plate


def test_the_relative_yaw_of_office_pairs_is_a_divergence(office):
    """The keyboard-mouse pair turns: goals whose mouse lies 40 degrees off the keyboard's line
    diverge from test layouts where it lies square; goals that copy the test yaws do not."""
    from lvdiffusor.evaluation.aggregate import orientation_scores, _pair_turns
    from lvdiffusor.evaluation.metrics import KLConfig

    rng = np.random.default_rng(5)
    scenes = [Scene(f"s{k}", [SceneObject("keyboard", 0.42, 0.14, 0.0, -0.2, yaw=rng.normal(0, 0.03)),
                              SceneObject("mouse", 0.06, 0.11, 0.3, -0.2, yaw=rng.normal(0, 0.05))])
              for k in range(20)]
    cfg = KLConfig(grid_size=32, bandwidth="scott", min_std=0.005, floor=1e-6, yaw_bins=90, yaw_std_deg=5.0)

    def goals(turn: float) -> list[np.ndarray]:
        out = []
        for s in scenes:
            poses = np.column_stack([s.positions(), s.yaws()])[None].repeat(2, axis=0)
            poses[:, 1, 2] += turn + rng.normal(0, 0.05, 2)
            out.append(poses)
        return out

    test = _pair_turns(scenes, office)
    assert set(test) == {"Keyboard2Mouse", "Keyboard2Mug", "Monitor2Keyboard"}  # none holds a round object
    assert len(test["Keyboard2Mug"]) == 0
    exact = orientation_scores(scenes, [goals(0.0)], office, test, cfg)
    off = orientation_scores(scenes, [goals(math.radians(40))], office, test, cfg)
    assert exact["kl"]["Keyboard2Mouse"]["mean"] < 0.5 < off["kl"]["Keyboard2Mouse"]["mean"]
    assert exact["js"]["Keyboard2Mouse"]["mean"] < off["js"]["Keyboard2Mouse"]["mean"]
    assert exact["kl"]["Keyboard2Mug"] is None  # no mug in these layouts: too few turns for a density
