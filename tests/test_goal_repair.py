"""Goal repair before execution: overlapping goals are separated, rule-keeping ones untouched."""

from __future__ import annotations

import numpy as np

from lvdiffusor.functional import has_collision, is_functional
from lvdiffusor.scene import Scene, SceneObject
from lvdiffusor.sim.goal_repair import repair_goal, repair_goals


def setting() -> Scene:
    return Scene("s", [SceneObject("plate", 0.26, 0.26), SceneObject("fork", 0.03, 0.18), SceneObject("knife", 0.02, 0.21)])


def test_collision_free_goal_is_kept(dinner):
    goal = np.array([[0.0, -0.1], [-0.18, -0.1], [0.17, -0.1]])
    r = repair_goal(dinner, setting(), goal)
    assert not r.changed and r.displacement_m == 0.0
    np.testing.assert_array_equal(r.goal, goal)


def test_overlapping_goal_is_separated_close_by(dinner):
    goal = np.array([[0.0, -0.1], [-0.12, -0.1], [0.17, -0.1]])  # the fork lies on the plate's rim
    r = repair_goal(dinner, setting(), goal)
    assert r.changed
    repaired = setting().with_positions(r.goal)
    assert not has_collision(repaired, dinner) and is_functional(repaired, dinner)
    assert 0.0 < r.displacement_m < 0.05  # about the 3.5 cm the fork needed, shared out


def test_metrics_count_the_repairs(dinner):
    goals = [np.array([[0.0, -0.1], [-0.18, -0.1], [0.17, -0.1]]), np.array([[0.0, -0.1], [-0.12, -0.1], [0.17, -0.1]])]
    fixed, m = repair_goals(dinner, [setting(), setting()], goals)
    assert m["goals"] == 2 and m["goals_repaired"] == 1 and m["mean_repair_m"] > 0
    np.testing.assert_array_equal(fixed[0], goals[0])
