"""`lvd bench orientation`: the scores it prints of goals as poses, and its refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lvdiffusor.bench.orientation import goal_layouts, main, score_orientation
from lvdiffusor.errors import LvdError
from lvdiffusor.scene import Scene, SceneObject


def _val(dinner):
    return Scene("v0", [SceneObject("plate", 0.26, 0.26, 0.0, 0.0), SceneObject("knife", 0.02, 0.21, 0.2, 0.0, yaw=0.1),
                        SceneObject("cup", 0.11, 0.08, 0.2, 0.2, yaw=-0.5)])


def test_a_goal_that_is_the_layout_scores_zero_and_a_turned_one_its_turn(dinner):
    val = _val(dinner)
    xy = val.positions()[None]
    exact = score_orientation([val], [xy], [val.yaws()[None]], dinner, True)
    assert exact["coverage"] == 0.0 and exact["se2_coverage"] == 0.0
    assert exact["median_yaw_deg"] == pytest.approx(0.0, abs=1e-9) and exact["within_10deg"] == 1.0
    # the knife turned a half turn is the same knife; the cup turned 20 degrees is not
    turned = val.yaws()[None] + [[0.0, math.pi, math.radians(20)]]
    got = score_orientation([val], [xy], [turned], dinner, True)
    assert got["coverage"] == 0.0
    assert got["median_yaw_deg"] == pytest.approx(10.0)  # the median of 0 (knife) and 20 (cup)
    assert got["worst_category"] == "cup" and got["worst_median_deg"] == pytest.approx(20.0)
    assert got["within_10deg"] == 0.5
    assert got["se2_coverage"] == pytest.approx((0.02 / math.radians(10)) ** 2 * math.radians(20) ** 2)
    # without a yaw of its own the yaw columns are left out
    plain = score_orientation([val], [xy], [val.yaws()[None]], dinner, False)
    assert plain["median_yaw_deg"] is None and plain["se2_coverage"] is None and plain["coverage"] == 0.0


def test_oriented_goal_boxes_collide_as_turned(dinner):
    val = _val(dinner)
    # the knife laid flat across the plate's right edge collides only when it is turned
    xy = np.array([[[0.0, 0.0], [0.2, 0.0], [0.2, 0.25]]])
    upright = score_orientation([val], [xy], [np.zeros((1, 3))], dinner, True)
    across = score_orientation([val], [xy], [np.array([[0.0, math.pi / 2, 0.0]])], dinner, True)
    assert upright["collision_rate"] == 0.0 and across["collision_rate"] == 1.0
    g = goal_layouts(val, xy, np.array([[0.0, math.pi / 2, 0.0]]))[0]
    assert [o.yaw for o in g.objects] == [0.0, math.pi / 2, 0.0] and g.positions().tolist() == xy[0].tolist()


def test_an_unknown_orientation_is_named():
    with pytest.raises(LvdError, match="--orientations: 'turned' is not one of none, embedded, wrapped"):
        main(["--orientations", "embedded,turned"])


def test_each_scene_is_scored_for_the_paired_test_against_none(dinner):
    """score_orientation keeps each scene's coverage, and against_none pairs two orientations
    scene by scene: a model closer on every scene wins them all, one equal on every scene ties."""
    from lvdiffusor.bench.orientation import against_none

    val = _val(dinner)
    near = val.positions()[None] + 0.01
    far = val.positions()[None] + 0.05
    a = score_orientation([val, val], [near, near], [np.zeros((1, 3))] * 2, dinner, True)
    b = score_orientation([val, val], [far, far], [np.zeros((1, 3))] * 2, dinner, False)
    assert len(a["scene_coverage"]) == 2 and a["coverage"] == pytest.approx(np.mean(a["scene_coverage"]))
    test = against_none(a["scene_coverage"], b["scene_coverage"])
    assert test["wins"] == 2 and test["losses"] == 0
    assert against_none(b["scene_coverage"], b["scene_coverage"])["p"] == 1.0
