"""Goal repair before execution: overlapping goals are separated, rule-keeping ones untouched."""

from __future__ import annotations

import numpy as np

from lvdiffusor.functional import has_collision, is_functional
from lvdiffusor.scene import Scene, SceneObject
from lvdiffusor.sim.goal_repair import repair_goal, repair_goals


def poses(xy) -> np.ndarray:
    """Returns the centres as upright poses (yaw 0)."""
    xy = np.asarray(xy, dtype=float)
    return np.concatenate([xy, np.zeros((len(xy), 1))], axis=1)


def setting() -> Scene:
    return Scene("s", [SceneObject("plate", 0.26, 0.26), SceneObject("fork", 0.03, 0.18), SceneObject("knife", 0.02, 0.21)])


def test_collision_free_goal_is_kept(dinner):
    goal = poses([[0.0, -0.1], [-0.18, -0.1], [0.17, -0.1]])
    r = repair_goal(dinner, setting(), goal)
    assert not r.changed and r.displacement_m == 0.0
    np.testing.assert_array_equal(r.goal, goal)


def test_overlapping_goal_is_separated_close_by(dinner):
    goal = poses([[0.0, -0.1], [-0.12, -0.1], [0.17, -0.1]])  # the fork lies on the plate's rim
    r = repair_goal(dinner, setting(), goal)
    assert r.changed
    repaired = setting().with_poses(r.goal)
    assert not has_collision(repaired, dinner) and is_functional(repaired, dinner)
    assert 0.0 < r.displacement_m < 0.05  # about the 3.5 cm the fork needed, shared out


def test_metrics_count_the_repairs(dinner):
    goals = [poses([[0.0, -0.1], [-0.18, -0.1], [0.17, -0.1]]), poses([[0.0, -0.1], [-0.12, -0.1], [0.17, -0.1]])]
    fixed, m = repair_goals(dinner, [setting(), setting()], goals)
    assert m["goals"] == 2 and m["goals_repaired"] == 1 and m["mean_repair_m"] > 0
    np.testing.assert_array_equal(fixed[0], goals[0])


def test_a_turned_goal_is_repaired_as_turned_and_keeps_its_yaws(dinner):
    # The knife lies across, a quarter turn: upright it would clear the plate, turned it covers the rim.
    goal = np.array([[0.0, -0.1, 0.0], [-0.2, -0.1, 0.0], [0.2, -0.1, np.pi / 2]])
    assert not has_collision(setting().with_positions(goal[:, :2]), dinner)
    r = repair_goal(dinner, setting(), goal)
    assert r.changed and r.goal.shape == (3, 3)
    np.testing.assert_array_equal(r.goal[:, 2], goal[:, 2])
    assert not has_collision(setting().with_poses(r.goal), dinner)


def test_centres_without_yaws_are_refused(dinner):
    import pytest

    with pytest.raises(ValueError, match="N x 3 poses"):
        repair_goal(dinner, setting(), np.zeros((3, 2)))
