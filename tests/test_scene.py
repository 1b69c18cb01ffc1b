"""The shared scene model, functional checks and the parquet contract."""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa
import pytest

from lvdiffusor.data import LAYOUT_SCHEMA, SchemaError, frame_to_scenes, read_table, scenes_to_frame, write_table
from lvdiffusor.functional import check_rules, has_collision, is_functional, out_of_workspace
from lvdiffusor.scene import PixelFrame, Scene, SceneObject, Workspace, box_iou, overlapping_pairs, pairwise_overlap


def right_handed_setting() -> Scene:
    return Scene(
        "s1",
        [
            SceneObject("plate", 0.26, 0.26, 0.0, -0.1),
            SceneObject("fork", 0.03, 0.18, -0.18, -0.1),
            SceneObject("knife", 0.02, 0.21, 0.17, -0.1),
            SceneObject("glass", 0.08, 0.08, 0.17, 0.1),
        ],
    )


def test_rules_follow_handedness(dinner, dinner_left):
    scene = right_handed_setting()
    assert is_functional(scene, dinner)
    left = check_rules(scene, dinner_left)
    assert left["fork_non_dominant_of_plate"] is False
    assert left["knife_dominant_of_plate"] is False
    mirrored = scene.with_positions(scene.positions() * np.array([-1.0, 1.0]))
    assert is_functional(mirrored, dinner_left)
    assert not is_functional(mirrored, dinner)


def test_collision_and_workspace(dinner):
    scene = right_handed_setting()
    assert not has_collision(scene, dinner)
    assert not out_of_workspace(scene, dinner)
    bumped = scene.with_positions(scene.positions() + np.array([[0, 0], [0.1, 0], [0, 0], [0, 0]]))
    assert has_collision(bumped, dinner)
    off = scene.with_positions(scene.positions() + np.array([[0.4, 0], [0, 0], [0, 0], [0, 0]]))
    assert out_of_workspace(off, dinner)


def test_stacking_pair_is_not_a_collision(dinner):
    scene = Scene("s", [SceneObject("saucer", 0.14, 0.14, 0.2, 0.1), SceneObject("cup", 0.11, 0.08, 0.2, 0.1)])
    assert not has_collision(scene, dinner)
    assert check_rules(scene, dinner)["cup_stacked_saucer"]
    assert overlapping_pairs(scene.objects) == [(0, 1)]


def test_pairwise_overlap_matches_scalar():
    objs = right_handed_setting().objects + [SceneObject("napkin", 0.2, 0.2, 0.05, -0.05)]
    scene = Scene("x", objs)
    mat = pairwise_overlap(scene.positions(), scene.sizes())
    pairs = {(i, j) for i in range(len(objs)) for j in range(i + 1, len(objs)) if mat[i, j] > 1e-5}
    assert pairs == set(overlapping_pairs(objs))


def test_pixel_frame_round_trip():
    frame = PixelFrame(Workspace(0.9, 0.6), 400)
    assert frame.size_px == (360, 240)
    assert frame.to_pixels(-0.45, 0.3) == (0.0, 0.0)
    obj = SceneObject("plate", 0.26, 0.2, 0.1, -0.05)
    back = frame.box_to_object("plate", *frame.object_to_box(obj))
    assert math.isclose(back.x, obj.x) and math.isclose(back.y, obj.y)
    assert math.isclose(back.width, obj.width) and math.isclose(back.height, obj.height)


def test_box_iou():
    assert box_iou((0, 0, 2, 2), (1, 0, 3, 2)) == pytest.approx(1 / 3)
    assert box_iou((0, 0, 1, 1), (2, 2, 3, 3)) == 0.0


def test_layout_table_round_trip(tmp_path):
    scenes = [right_handed_setting()]
    df = scenes_to_frame(scenes, "dinner_vanilla", "train")
    path = tmp_path / "t.parquet"
    write_table(df, path, LAYOUT_SCHEMA)
    assert not list(tmp_path.glob(".*")), "no temp file is left behind"
    back = frame_to_scenes(read_table(path, LAYOUT_SCHEMA))
    assert back[0].categories == scenes[0].categories
    np.testing.assert_allclose(back[0].positions(), scenes[0].positions(), atol=1e-6)


def test_wrong_schema_names_the_column(tmp_path):
    df = scenes_to_frame([right_handed_setting()], "dinner_vanilla", "train")
    path = tmp_path / "bad.parquet"
    write_table(df, path, {**LAYOUT_SCHEMA, "x": pa.float64()})
    with pytest.raises(SchemaError, match=r"bad\.parquet: column 'x' has type double, expected float"):
        read_table(path, LAYOUT_SCHEMA)
    write_table(df, path, {k: v for k, v in LAYOUT_SCHEMA.items() if k != "category"})
    with pytest.raises(SchemaError, match="missing column 'category'"):
        read_table(path, LAYOUT_SCHEMA)


def test_unwritable_value_is_named(tmp_path):
    df = scenes_to_frame([right_handed_setting()], "dinner_vanilla", "train")
    df["object_index"] = ["a", "b", "c", "d"]
    with pytest.raises(SchemaError, match="object_index"):
        write_table(df, tmp_path / "x.parquet", LAYOUT_SCHEMA)
    assert not (tmp_path / "x.parquet").exists()
