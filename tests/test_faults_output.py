"""Issue 28, writing over what is not a regular file: a device node, a FIFO or a symlink given as
an output is written, never replaced by a regular file; `--output -` is standard output; an
--output that is one of the inputs is refused before any work.

The device nodes are made in tmp_path (never the system's /dev/null), which needs root.
"""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from lvdiffusor import io
from lvdiffusor.cli import main

PLATE = {"category": "plate", "width": 0.26, "height": 0.26, "x": 0.0, "y": 0.0}
SCENES = {"scenes": [{"id": "s1", "objects": [PLATE]}]}
PNG = b"\x89PNG\r\n\x1a\n"

ROOT = Path(__file__).resolve().parents[1]
needs_root = pytest.mark.skipif(os.geteuid() != 0, reason="making a device node needs root")


def _null_device(folder: Path) -> Path:
    """Returns a character device like /dev/null (major 1, minor 3) made in `folder`."""
    path = folder / "null"
    os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    return path


def _leftovers(folder: Path, *keep: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p not in keep)


def _write_json_items(path, obj):
    io.write_json_items(path, "scenes", obj["scenes"])


def _atomic_path(path, obj):
    with io.atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(obj))


WRITERS = {
    "write_json": io.write_json,
    "write_text": lambda p, o: io.write_text(p, json.dumps(o)),
    "write_bytes": lambda p, o: io.write_bytes(p, json.dumps(o).encode()),
    "write_json_items": _write_json_items,
    "atomic_path": _atomic_path,
}


@needs_root
@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_a_device_node_is_written_in_place(tmp_path, writer):
    dev = _null_device(tmp_path)
    WRITERS[writer](dev, SCENES)
    assert stat.S_ISCHR(os.lstat(dev).st_mode) and os.lstat(dev).st_rdev == os.makedev(1, 3)
    assert _leftovers(tmp_path, dev) == []  # no temp file beside it


def _read_fifo(path: Path, into: list) -> threading.Thread:
    def read():
        with open(path, "rb") as f:
            into.append(f.read())

    t = threading.Thread(target=read, daemon=True)
    t.start()
    return t


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_a_fifo_is_written_in_place(tmp_path, writer):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = _read_fifo(fifo, got)
    try:
        WRITERS[writer](fifo, SCENES)
    finally:
        reader.join(10)
        if reader.is_alive():  # the writer never opened it: let the reader go
            try:  # non-blocking: a reader that has just got its bytes and let go must not hang us
                os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
            except OSError:
                pass
            reader.join(10)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert json.loads(got[0]) == SCENES
    assert _leftovers(tmp_path, fifo) == []


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_a_symlink_stays_a_link_and_its_target_is_written(tmp_path, writer):
    target = tmp_path / "real" / "out.json"
    target.parent.mkdir()
    target.write_text("old")
    link = tmp_path / "out.json"
    link.symlink_to(Path("real") / "out.json")  # relative, as `ln -s` makes them
    WRITERS[writer](link, SCENES)
    assert link.is_symlink() and os.readlink(link) == str(Path("real") / "out.json")
    assert json.loads(target.read_text()) == SCENES
    assert _leftovers(target.parent, target) == []
    # A dangling link: its target is created, the link kept.
    dangling = tmp_path / "new.json"
    dangling.symlink_to(tmp_path / "real" / "new.json")
    WRITERS[writer](dangling, SCENES)
    assert dangling.is_symlink() and json.loads((tmp_path / "real" / "new.json").read_text()) == SCENES


@needs_root
def test_a_symlink_to_a_device_keeps_both(tmp_path):
    dev = _null_device(tmp_path)
    link = tmp_path / "to-null"
    link.symlink_to(dev)
    io.write_json(link, SCENES)
    assert link.is_symlink() and stat.S_ISCHR(os.lstat(dev).st_mode)


def test_a_link_to_an_open_descriptor_is_written_through(tmp_path):
    """/dev/stdout is a link to /proc/self/fd/1: what is written goes to the descriptor. Tried on
    a link of the same kind in tmp_path, so that the system's /dev/stdout is never at risk."""
    link = tmp_path / "stdout"
    link.symlink_to("/proc/self/fd/1")
    code = f"from lvdiffusor import io; io.write_json({str(link)!r}, {SCENES!r})"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == SCENES
    assert link.is_symlink() and os.readlink(link) == "/proc/self/fd/1"


@needs_root
def test_lvd_sample_writes_a_device_and_a_fifo_given_as_output(tmp_path, small_model_path):
    src = tmp_path / "in.json"
    src.write_text(json.dumps(SCENES))
    dev = _null_device(tmp_path)
    argv = ["sample", "--domain", "dinner_vanilla", "--input", str(src), "--model", str(small_model_path),
            "--solver", "heun", "--output"]
    assert main([*argv, str(dev)]) == 0
    assert stat.S_ISCHR(os.lstat(dev).st_mode)
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = _read_fifo(fifo, got)
    assert main([*argv, str(fifo)]) == 0
    reader.join(30)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert [s["id"] for s in json.loads(got[0])["scenes"]] == ["s1"]
    assert _leftovers(tmp_path, src, dev, fifo) == []


def test_lvd_sample_output_dash_is_stdout(tmp_path, small_model_path, capsys, monkeypatch):
    monkeypatch.setenv("LVD_ROOT", str(ROOT))  # params.yaml, from a folder where "-" may land
    monkeypatch.chdir(tmp_path)
    src = tmp_path / "in.json"
    src.write_text(json.dumps(SCENES))
    rc = main(["sample", "--domain", "dinner_vanilla", "--input", str(src), "--num-samples", "2",
               "--output", "-", "--model", str(small_model_path), "--solver", "heun"])
    out, err = capsys.readouterr()
    assert rc == 0
    doc = json.loads(out)  # stdout holds the samples alone
    assert [s["id"] for s in doc["scenes"]] == ["s1"] and len(doc["scenes"][0]["samples"]) == 2
    assert "1 scenes x 2 samples" in err
    assert not (tmp_path / "-").exists()


def test_lvd_render_output_dash_is_a_png_on_stdout(tmp_path, capsysbinary, monkeypatch):
    monkeypatch.setenv("LVD_ROOT", str(ROOT))  # params.yaml, from a folder where "-" may land
    monkeypatch.chdir(tmp_path)
    src = tmp_path / "in.json"
    src.write_text(json.dumps(SCENES))
    rc = main(["render", "--domain", "dinner_vanilla", "--input", str(src), "--output", "-"])
    out, err = capsysbinary.readouterr()
    assert rc == 0 and out.startswith(PNG) and b"wrote -" in err
    assert not (tmp_path / "-").exists()


def test_lvd_execute_output_dash_is_json_on_stdout(tmp_path, small_model_path, capsys, monkeypatch):
    monkeypatch.setenv("LVD_ROOT", str(ROOT))  # params.yaml, from a folder where "-" may land
    monkeypatch.chdir(tmp_path)
    src = tmp_path / "in.json"
    src.write_text(json.dumps(SCENES))
    rc = main(["execute", "--domain", "dinner_vanilla", "--input", str(src), "--output", "-",
               "--model", str(small_model_path), "--seed", "1"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    doc = json.loads(out)
    assert [s["id"] for s in doc["scenes"]] == ["s1"] and "summary" in doc
    assert "s1: " in err
    assert not (tmp_path / "-").exists()


def _same_file_spellings(src: Path) -> list[str]:
    link = src.with_name("link.json")
    link.symlink_to(src.name)
    return [str(src), str(src.parent / "." / src.name), str(link)]


@pytest.mark.parametrize("command", ["sample", "render", "execute"])
def test_output_equal_to_input_is_refused_before_any_work(tmp_path, small_model_path, capsys, command):
    src = tmp_path / "in.json"
    src.write_text(json.dumps(SCENES))
    before = src.read_bytes()
    extra = {"sample": ["--model", str(small_model_path), "--solver", "heun"],
             "render": [], "execute": ["--model", str(small_model_path)]}[command]
    for spelling in _same_file_spellings(src):
        rc = main([command, "--domain", "dinner_vanilla", "--input", str(src), "--output", spelling, *extra])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and len(err.splitlines()) == 1, err
        assert err.startswith(f"lvd {command}: error: --output") and "--input" in err, err
        assert src.read_bytes() == before and not src.is_symlink()


def test_output_equal_to_the_model_is_refused(tmp_path, small_model_path, capsys):
    src = tmp_path / "in.json"
    src.write_text(json.dumps(SCENES))
    model = tmp_path / "model.pt"
    model.write_bytes(small_model_path.read_bytes())
    rc = main(["sample", "--domain", "dinner_vanilla", "--input", str(src), "--output", str(model),
               "--model", str(model)])
    assert rc == 2 and "--model" in capsys.readouterr().err
    assert model.read_bytes() == small_model_path.read_bytes()
