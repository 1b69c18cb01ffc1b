"""Issue 28, unbounded work: an input is read up to scenefile.MAX_INPUT_BYTES however it comes
(a large file, a device, a FIFO), and `lvd render` bounds its figure and refuses what it cannot
draw, instead of running until the kernel or the user kills it.

The cases that used to hang or eat the memory run `lvd` in a subprocess with a timeout and an
address-space limit, so that a regression fails the test instead of the machine.
"""

from __future__ import annotations

import json
import os
import resource
import stat
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from PIL import Image

from lvdiffusor import scenefile
from lvdiffusor.cli import main

PLATE = {"category": "plate", "width": 0.26, "height": 0.26, "x": 0.0, "y": 0.0}
ROOT = Path(__file__).resolve().parents[1]


def _limited():
    resource.setrlimit(resource.RLIMIT_AS, (4 * 2**30, 4 * 2**30))


def _lvd(*argv, timeout=240) -> subprocess.CompletedProcess:
    """Runs `lvd ARGV` with 4 GB of address space; a timeout is a failure (it hung)."""
    try:
        return subprocess.run([sys.executable, "-m", "lvdiffusor.cli", *map(str, argv)], capture_output=True,
                              text=True, timeout=timeout, preexec_fn=_limited, cwd=ROOT, check=False)
    except subprocess.TimeoutExpired:
        pytest.fail(f"lvd {' '.join(map(str, argv))[:200]} ran past {timeout} s")


def _one_line(proc: subprocess.CompletedProcess, command: str) -> str:
    err = proc.stderr.strip()
    lines = [line for line in err.splitlines() if not line.startswith("pybullet build time")]
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in err, err[-2000:]
    assert lines[0].startswith(f"lvd {command}: error: "), lines[0]
    return lines[0]


# --- inputs ---------------------------------------------------------------------------------


def test_the_limit_is_stated_in_help():
    assert scenefile.MAX_INPUT_BYTES == 64 * 2**20
    for command in ("sample", "render", "execute"):
        proc = subprocess.run([sys.executable, "-m", "lvdiffusor.cli", command, "--help"], capture_output=True,
                              text=True, timeout=120, cwd=ROOT, check=False)
        assert "64 MB" in " ".join(proc.stdout.split()), proc.stdout
    assert "64 MB" in (ROOT / "README.md").read_text()


@pytest.mark.skipif(os.geteuid() != 0, reason="making a device node needs root")
@pytest.mark.parametrize("command", ["sample", "render", "execute"])
def test_an_endless_device_is_read_only_up_to_the_limit(tmp_path, small_model_path, command):
    zero = tmp_path / "zero"
    os.mknod(zero, stat.S_IFCHR | 0o444, os.makedev(1, 5))  # like /dev/zero, in tmp_path
    extra = {"sample": ["--output", tmp_path / "o.json", "--model", small_model_path],
             "render": ["--output", tmp_path / "o.png"], "execute": ["--model", small_model_path]}[command]
    line = _one_line(_lvd(command, "--domain", "dinner_vanilla", "--input", zero, *extra), command)
    assert str(zero) in line and "larger than the 64 MB" in line, line


def test_a_fifo_is_read_only_up_to_the_limit(tmp_path, small_model_path, capsys, monkeypatch):
    monkeypatch.setattr(scenefile, "MAX_INPUT_BYTES", 10_000)
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)

    def write():  # more than the limit, as a valid start of a scene file; stops when the reader goes
        try:
            with open(fifo, "wb") as f:
                f.write(b'{"scenes": [' + b" " * 100_000 + b"]}")
        except BrokenPipeError:
            pass

    writer = threading.Thread(target=write, daemon=True)
    writer.start()
    rc = main(["sample", "--domain", "dinner_vanilla", "--input", str(fifo), "--output", str(tmp_path / "o.json"),
               "--model", str(small_model_path)])
    err = capsys.readouterr().err.strip()
    writer.join(10)
    assert rc == 2 and len(err.splitlines()) == 1 and str(fifo) in err and "larger than" in err, err


@pytest.mark.parametrize("command", ["sample", "render", "execute"])
def test_a_large_regular_file_is_refused_by_its_size(tmp_path, small_model_path, capsys, monkeypatch, command):
    monkeypatch.setattr(scenefile, "MAX_INPUT_BYTES", 1000)
    src = tmp_path / "big.json"
    src.write_text(json.dumps({"scenes": [{"id": f"s{i}", "objects": [PLATE]} for i in range(100)]}))
    extra = {"sample": ["--output", str(tmp_path / "o.json"), "--model", str(small_model_path)],
             "render": ["--output", str(tmp_path / "o.png")], "execute": ["--model", str(small_model_path)]}[command]
    rc = main([command, "--domain", "dinner_vanilla", "--input", str(src), *extra])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "big.json: larger than" in err, err


def test_a_file_at_the_limit_is_read(tmp_path, monkeypatch):
    doc = json.dumps({"scenes": [{"id": "s1", "objects": [PLATE]}]})
    src = tmp_path / "in.json"
    src.write_text(doc)
    monkeypatch.setattr(scenefile, "MAX_INPUT_BYTES", len(doc))
    assert [s.id for s in scenefile.read_scenes(src)] == ["s1"]


# --- render ---------------------------------------------------------------------------------


@pytest.mark.parametrize("obj, field", [
    (dict(PLATE, x=1e300), "'x'"),
    (dict(PLATE, y=-1e300), "'y'"),
    (dict(PLATE, x=1e4), "'x'"),
    (dict(PLATE, width=1e300), "'width'"),
    (dict(PLATE, height=5e5), "'height'"),
])
def test_render_refuses_coordinates_it_cannot_draw(tmp_path, obj, field):
    src = tmp_path / "far.json"
    src.write_text(json.dumps({"scenes": [{"id": "s1", "objects": [PLATE, obj]}]}))
    line = _one_line(_lvd("render", "--domain", "dinner_vanilla", "--input", src, "--output", tmp_path / "o.png"),
                     "render")
    assert "far.json: scene s1: object 1: field " + field in line, line
    assert not (tmp_path / "o.png").exists()


def test_render_refuses_far_coordinates_in_a_samples_file_and_a_table(tmp_path, dinner):
    from lvdiffusor.data import LAYOUT_SCHEMA, scenes_to_frame, write_table
    from lvdiffusor.scene import Scene, SceneObject

    src = tmp_path / "samples.json"
    src.write_text(json.dumps({"scenes": [{"id": "s1", "samples": [[{"category": "plate", "x": 0.0, "y": 0.0}],
                                                                    [{"category": "plate", "x": 0.0, "y": 1e30}]]}]}))
    line = _one_line(_lvd("render", "--domain", "dinner_vanilla", "--input", src, "--output", tmp_path / "o.png"),
                     "render")
    assert "scene s1: sample 1: object 0: field 'y'" in line, line
    table = tmp_path / "t.parquet"
    write_table(scenes_to_frame([Scene("t1", [SceneObject("plate", 0.2, 0.2, 3e30, 0.0)])], dinner.name, "train"),
                table, LAYOUT_SCHEMA)
    line = _one_line(_lvd("render", "--domain", "dinner_vanilla", "--input", table, "--output", tmp_path / "o.png"),
                     "render")
    assert "t.parquet: scene t1: object 0: field 'x'" in line, line


def test_render_draws_a_ten_megabyte_id_with_a_cut_title(tmp_path):
    src = tmp_path / "id.json"
    src.write_text(json.dumps({"scenes": [{"id": "s" * 10_000_000, "objects": [PLATE]}]}))
    proc = _lvd("render", "--domain", "dinner_vanilla", "--input", src, "--output", tmp_path / "o.png")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert Image.open(tmp_path / "o.png").size[0] == 400


def test_render_bounds_the_figure_of_ten_thousand_samples(tmp_path):
    from lvdiffusor.render import MAX_PANELS, MAX_SIDE_PX

    src = tmp_path / "many.json"
    layout = [{"category": "plate", "x": 0.0, "y": 0.0}]
    src.write_text(json.dumps({"scenes": [{"id": f"s{i}", "samples": [layout] * 10_000} for i in range(3)]}))
    proc = _lvd("render", "--domain", "dinner_vanilla", "--input", src, "--output", tmp_path / "o.png")
    assert proc.returncode == 0, proc.stderr[-2000:]
    w, h = Image.open(tmp_path / "o.png").size
    assert w <= MAX_SIDE_PX and h <= MAX_SIDE_PX and (w // 400) * 3 <= MAX_PANELS
    assert "of the 10000 samples of each scene" in proc.stdout and "at most 256 panels" in proc.stdout, proc.stdout


def test_render_bounds_the_scenes_of_one_column(tmp_path, capsys):
    """--ncols 1 and --max 1000: a column of 1,000 panels would be 345,000 px high."""
    src = tmp_path / "col.json"
    src.write_text(json.dumps({"scenes": [{"id": f"s{i}", "objects": [PLATE]} for i in range(300)]}))
    proc = _lvd("render", "--domain", "dinner_vanilla", "--input", src, "--output", tmp_path / "o.png",
                "--ncols", "1", "--max", "1000")
    assert proc.returncode == 0, proc.stderr[-2000:]
    from lvdiffusor.render import MAX_SIDE_PX

    assert Image.open(tmp_path / "o.png").size[1] <= MAX_SIDE_PX
    assert "drawing the first" in proc.stdout and "px a side" in proc.stdout


@pytest.mark.parametrize("ncols", ["0", "-3", "100000"])
def test_render_refuses_ncols_no_png_holds(tmp_path, capsys, ncols):
    src = tmp_path / "in.json"
    src.write_text(json.dumps({"scenes": [{"id": f"s{i}", "objects": [PLATE]} for i in range(100)]}))
    rc = main(["render", "--domain", "dinner_vanilla", "--input", str(src), "--output", str(tmp_path / "o.png"),
               "--ncols", ncols])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "--ncols must be 1 to" in err, err
    assert not (tmp_path / "o.png").exists()


def test_render_grid_refuses_what_it_cannot_draw(tmp_path, dinner):
    from lvdiffusor.render import MAX_PANELS, RenderError, render_grid
    from lvdiffusor.scene import Scene, SceneObject

    one = Scene("s", [SceneObject("plate", 0.2, 0.2, 0.0, 0.0)])
    with pytest.raises(RenderError, match="panels"):
        render_grid([one] * (MAX_PANELS + 1), dinner, tmp_path / "a.png", ncols=16)
    with pytest.raises(RenderError, match="px"):
        render_grid([one] * 200, dinner, tmp_path / "b.png", ncols=200)
    with pytest.raises(RenderError, match=r"scene 'x\\ny': object 0: field 'x'"):
        render_grid([Scene("x\ny", [SceneObject("plate", 0.2, 0.2, float("inf"), 0.0)])], dinner, tmp_path / "c.png")
    with pytest.raises(RenderError, match="ncols"):
        render_grid([one], dinner, tmp_path / "d.png", ncols=0)
    assert list(tmp_path.iterdir()) == []
