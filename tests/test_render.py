"""lvd render: every input format gives a PNG of the expected size; bad input one clear line."""

from __future__ import annotations

import json
import re

import numpy as np
import pyarrow as pa
import pytest
from PIL import Image

from lvdiffusor.cli import main
from lvdiffusor.data import LAYOUT_SCHEMA, scenes_to_frame, write_table
from lvdiffusor.render import category_colour, grid_size_px, render_grid
from lvdiffusor.scene import Scene, SceneObject

PLACE = [
    {"category": "plate", "width": 0.26, "height": 0.26, "x": 0.0, "y": -0.05},
    {"category": "fork", "width": 0.03, "height": 0.18, "x": 0.2, "y": -0.05},
    {"category": "knife", "width": 0.02, "height": 0.21, "x": -0.18, "y": -0.05},
]


def _scene(sid: str, dx: float = 0.0) -> Scene:
    return Scene(sid, [SceneObject(o["category"], o["width"], o["height"], o["x"] + dx, o["y"]) for o in PLACE])


def _png(path):
    img = Image.open(path)
    assert img.format == "PNG"
    return img


def test_grid_has_the_size_it_promises(tmp_path, dinner_left, office):
    # 5 panels in 4 columns: 4 wide, 2 rows; one panel is 400 px wide at 100 dpi.
    w, h = grid_size_px(5, dinner_left, ncols=4)
    assert w == 1600
    one_w, one_h = grid_size_px(1, dinner_left)
    assert (one_w, 2 * one_h) == (400, h)
    out = render_grid([_scene(f"s{i}", 0.01 * i) for i in range(5)], dinner_left, tmp_path / "g.png")
    assert _png(out).size == (w, h)
    # The office desk is wider than it is deep, so its panel is flatter than the dinner one.
    assert grid_size_px(1, office)[1] < one_h


def test_panel_shows_objects_in_their_category_colour(tmp_path, dinner):
    out = render_grid([_scene("s1")], dinner, tmp_path / "one.png")
    pixels = np.asarray(_png(out).convert("RGB")).astype(int)
    plate = np.array(category_colour(dinner, "plate")[:3]) * 255
    # Blended with alpha 0.75 over the table colour, so compare loosely; the plate is big.
    table = np.array([0xEF, 0xE6, 0xD2])
    expected = 0.75 * plate + 0.25 * table
    close = np.abs(pixels - expected).sum(axis=2) < 12
    assert close.sum() > 2000
    assert category_colour(dinner, "plate") != category_colour(dinner, "fork")


def test_empty_grid_is_an_error(tmp_path, dinner):
    from lvdiffusor.render import RenderError

    with pytest.raises(RenderError, match="no scenes"):
        render_grid([], dinner, tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()


def test_cli_scene_file(tmp_path, dinner_left, capsys):
    scenes = {"scenes": [{"id": "a", "objects": PLACE}, {"id": "b", "objects": [dict(o, x=None, y=None) for o in PLACE]},
                         {"id": "c", "objects": PLACE}]}
    src = tmp_path / "scenes.json"
    src.write_text(json.dumps(scenes))
    out = tmp_path / "scenes.png"
    assert main(["render", "--domain", "dinner_lefthanded", "--input", str(src), "--output", str(out)]) == 0
    assert _png(out).size == grid_size_px(3, dinner_left)
    assert main(["render", "--domain", "dinner_lefthanded", "--input", str(src), "--output", str(out),
                 "--scene", "c", "a"]) == 0
    assert _png(out).size == grid_size_px(2, dinner_left)


def test_cli_samples_side_by_side(tmp_path, dinner):
    k = 3
    samples = {"scenes": [{"id": sid, "samples": [[{"category": o["category"], "x": o["x"] + 0.01 * j, "y": o["y"]}
                                                   for o in PLACE] for j in range(k)]} for sid in ("s1", "s2")]}
    src = tmp_path / "samples.json"
    src.write_text(json.dumps(samples))
    sizes = tmp_path / "scenes.json"
    sizes.write_text(json.dumps({"scenes": [{"id": "s1", "objects": PLACE}, {"id": "s2", "objects": PLACE}]}))
    out = tmp_path / "samples.png"
    assert main(["render", "--domain", "dinner_vanilla", "--input", str(src), "--output", str(out)]) == 0
    # K samples of a scene side by side: K columns, one row per scene.
    assert _png(out).size == grid_size_px(2 * k, dinner, ncols=k)
    assert main(["render", "--domain", "dinner_vanilla", "--input", str(src), "--output", str(out),
                 "--scenes", str(sizes), "--max", "1"]) == 0
    assert _png(out).size == grid_size_px(k, dinner, ncols=k)


def test_cli_parquet_table(tmp_path, dinner, capsys):
    scenes = [_scene(f"t{i}", 0.01 * i) for i in range(6)]
    df = scenes_to_frame(scenes, "dinner_vanilla", "train")
    path = tmp_path / "full.parquet"
    write_table(df, path, LAYOUT_SCHEMA)
    out = tmp_path / "table.png"
    assert main(["render", "--domain", "dinner_vanilla", "--input", str(path), "--output", str(out),
                 "--max", "5", "--ncols", "5"]) == 0
    assert _png(out).size == grid_size_px(5, dinner, ncols=5)
    assert "drawing the first 5 of 6 scenes" in capsys.readouterr().out


def _one_error_line(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    return err


@pytest.mark.parametrize(
    "objects, message",
    [
        ([dict(PLACE[0], category="teapot")], r"scene s1: object 0: field 'category': 'teapot' is not in the vocabulary"),
        ([{k: v for k, v in PLACE[0].items() if k != "width"}], r"scene s1: object 0: missing field 'width'"),
        ([dict(PLACE[0], x="left")], r"scene s1: object 0: field 'x' must be a finite number"),
        ([], r"scene s1: field 'objects' must be a non-empty list"),
    ],
)
def test_cli_bad_scene_file_is_one_line(tmp_path, capsys, objects, message):
    src = tmp_path / "bad.json"
    src.write_text(json.dumps({"scenes": [{"id": "s1", "objects": objects}]}))
    err = _one_error_line(capsys, ["render", "--domain", "dinner_vanilla", "--input", str(src),
                                   "--output", str(tmp_path / "o.png")])
    assert re.search(message, err), err
    assert not (tmp_path / "o.png").exists()


def test_cli_nan_and_broken_files(tmp_path, capsys):
    src = tmp_path / "nan.json"
    src.write_text('{"scenes": [{"id": "s1", "objects": [{"category": "plate", "width": NaN, "height": 0.2}]}]}')
    err = _one_error_line(capsys, ["render", "--domain", "dinner_vanilla", "--input", str(src), "--output",
                                   str(tmp_path / "o.png")])
    assert "NaN is not a finite number" in err and "nan.json" in err
    src.write_text("{not json")
    assert "not valid JSON" in _one_error_line(
        capsys, ["render", "--domain", "dinner_vanilla", "--input", str(src), "--output", str(tmp_path / "o.png")])
    missing = tmp_path / "nothing.json"
    assert "not found" in _one_error_line(
        capsys, ["render", "--domain", "dinner_vanilla", "--input", str(missing), "--output", str(tmp_path / "o.png")])
    src.write_text(json.dumps({"scenes": [{"id": "s1", "objects": PLACE}]}))
    assert "no scene 'zz'" in _one_error_line(
        capsys, ["render", "--domain", "dinner_vanilla", "--input", str(src), "--output", str(tmp_path / "o.png"),
                 "--scene", "zz"])


def test_cli_bad_parquet_names_column_and_scene(tmp_path, capsys):
    df = scenes_to_frame([_scene("s1"), _scene("s2")], "dinner_vanilla", "train")
    path = tmp_path / "wrong.parquet"
    write_table(df.drop(columns=["x"]).assign(x=df["x"].astype(str)), path,
                {**{k: v for k, v in LAYOUT_SCHEMA.items() if k != "x"}, "x": pa.string()})
    err = _one_error_line(capsys, ["render", "--domain", "dinner_vanilla", "--input", str(path), "--output",
                                   str(tmp_path / "o.png")])
    assert "wrong.parquet" in err and "'x'" in err
    df.loc[df.index[4], "y"] = np.nan
    write_table(df, path, LAYOUT_SCHEMA)
    err = _one_error_line(capsys, ["render", "--domain", "dinner_vanilla", "--input", str(path), "--output",
                                   str(tmp_path / "o.png")])
    assert "scene s2" in err and "'y'" in err
    write_table(df.assign(y=0.0), path, LAYOUT_SCHEMA)
    err = _one_error_line(capsys, ["render", "--domain", "office_vanilla", "--input", str(path), "--output",
                                   str(tmp_path / "o.png")])
    assert "domain 'dinner_vanilla'" in err


def test_a_turned_object_is_drawn_as_its_oriented_box_with_a_heading(tmp_path, dinner, capsys):
    """A knife lying across the table (yaw pi/2) is drawn 0.21 m wide and 0.02 m deep, not as the
    upright box; the cup (symmetry none) gets its notch on the +width side, the plate (full) none."""
    import math

    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon, Rectangle

    from lvdiffusor.render import draw_scene

    scene = Scene("t", [SceneObject("plate", 0.26, 0.26, 0.0, 0.0), SceneObject("knife", 0.02, 0.21, 0.0, 0.2, yaw=math.pi / 2),
                        SceneObject("cup", 0.11, 0.08, 0.3, 0.0)])
    ax = Figure().add_subplot()
    draw_scene(ax, scene, dinner)
    (knife,) = [p for p in ax.patches if isinstance(p, Polygon) and not isinstance(p, Rectangle)]
    xy = knife.get_xy()
    assert np.ptp(xy[:, 0]) == pytest.approx(0.21) and np.ptp(xy[:, 1]) == pytest.approx(0.02)
    marks = [line.get_xydata() for line in ax.lines][1:]  # the first line is the user's edge
    assert len(marks) == 2  # the knife's axis and the cup's notch; the plate has none
    notch = marks[1]
    assert notch[:, 0].max() == pytest.approx(0.3 + 0.055) and np.allclose(notch[:, 1], 0.0)
    path = tmp_path / "turned.json"
    path.write_text(json.dumps({"scenes": [{"id": "t", "objects": [
        {"category": "knife", "width": 0.02, "height": 0.21, "x": 0.0, "y": 0.0, "yaw": "across"}]}]}))
    assert main(["render", "--domain", "dinner_vanilla", "--input", str(path), "--output", str(tmp_path / "o.png")]) == 2
    assert "field 'yaw' must be a finite number" in capsys.readouterr().err
