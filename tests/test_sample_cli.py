"""`lvd sample` (DESIGN.md section 5): the output contract and one clear line for bad input."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
import torch

from lvdiffusor.cli import main
from lvdiffusor.diffusion import new_model, save_model

SMALL = {"hidden": 32, "category_embedding": 8, "time_embedding": 16, "sigma_min": 0.01,
         "sigma_max": 5.0, "eps": 1e-3}
PLATE = {"category": "plate", "width": 0.26, "height": 0.26, "x": 0.1, "y": -0.05}
FORK = {"category": "fork", "width": 0.03, "height": 0.18}


@pytest.fixture(scope="module")
def model_path(tmp_path_factory, dinner):
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("model") / "full.pt"
    save_model(path, new_model(dinner.name, dinner.categories, dinner.ws, dinner.max_objects, SMALL, "cpu"))
    return path


def _sample(tmp_path, doc, model, *extra, raw: str | None = None):
    src = tmp_path / "in.json"
    src.write_text(raw if raw is not None else json.dumps(doc))
    out = tmp_path / "out.json"
    argv = ["sample", "--domain", "dinner_vanilla", "--input", str(src), "--num-samples", "3",
            "--output", str(out), "--model", str(model), "--solver", "heun", *extra]
    return main(argv), out


def test_samples_follow_the_contract(tmp_path, model_path, dinner, capsys):
    doc = {"scenes": [{"id": "s1", "objects": [PLATE, FORK]}, {"id": "s2", "objects": [FORK, PLATE, FORK]}]}
    rc, out = _sample(tmp_path, doc, model_path, "--seed", "4")
    assert rc == 0
    res = json.loads(out.read_text())
    assert [s["id"] for s in res["scenes"]] == ["s1", "s2"]
    for scene, given in zip(res["scenes"], doc["scenes"]):
        assert len(scene["samples"]) == 3
        for layout in scene["samples"]:
            assert [o["category"] for o in layout] == [o["category"] for o in given["objects"]]
            for o, g in zip(layout, given["objects"]):
                assert set(o) == {"category", "x", "y"} and math.isfinite(o["x"])
                assert abs(o["x"]) + g["width"] / 2 <= dinner.ws.width / 2 + 1e-5
                assert abs(o["y"]) + g["height"] / 2 <= dinner.ws.height / 2 + 1e-5
    assert "2 scenes x 3 samples" in capsys.readouterr().out
    rc, out2 = _sample(tmp_path, doc, model_path, "--seed", "4")
    assert json.loads(out2.read_text()) == res  # seeded


BAD = {
    "unknown category": ({"scenes": [{"id": "s1", "objects": [PLATE, dict(FORK, category="spork")]}]},
                         ["scene s1", "object 1", "category 'spork'"]),
    "missing field": ({"scenes": [{"id": "s1", "objects": [{"category": "plate", "height": 0.2}]}]},
                      ["scene s1", "object 0", "'width'"]),
    "empty scene": ({"scenes": [{"id": "s7", "objects": []}]}, ["scene s7", "'objects'", "empty"]),
    "too many objects": ({"scenes": [{"id": "big", "objects": [FORK] * 9}]}, ["scene big", "9 objects", "at most 8"]),
    "negative size": ({"scenes": [{"id": "s1", "objects": [dict(PLATE, height=-1)]}]}, ["scene s1", "'height'"]),
    "no scenes": ({"scenes": []}, ["'scenes' is empty"]),
    "missing id": ({"scenes": [{"objects": [PLATE]}]}, ["scene 0", "'id'"]),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_gives_one_line_naming_scene_and_field(tmp_path, model_path, capsys, case):
    doc, needles = BAD[case]
    rc, out = _sample(tmp_path, doc, model_path)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and not out.exists()
    assert len(err.splitlines()) == 1 and err.startswith("lvd sample: error:")
    for needle in needles:
        assert needle in err, (needle, err)


def test_nan_and_bad_json(tmp_path, model_path, capsys):
    rc, _ = _sample(tmp_path, None, model_path,
                    raw='{"scenes": [{"id": "s1", "objects": [{"category": "plate", "width": 0.2, "height": 0.2, "x": NaN}]}]}')
    err = capsys.readouterr().err
    assert rc == 2 and "scene s1: object 0: field 'x' must be a finite number" in err
    rc, _ = _sample(tmp_path, None, model_path, raw='{"scenes": [')
    err = capsys.readouterr().err
    assert rc == 2 and "in.json: not valid JSON" in err


def test_missing_truncated_and_foreign_model(tmp_path, model_path, capsys):
    doc = {"scenes": [{"id": "s1", "objects": [PLATE]}]}
    rc, _ = _sample(tmp_path, doc, tmp_path / "absent.pt")
    assert rc == 2 and "absent.pt: model file not found" in capsys.readouterr().err
    cut = tmp_path / "cut.pt"
    cut.write_bytes(model_path.read_bytes()[:1000])
    rc, _ = _sample(tmp_path, doc, cut)
    assert rc == 2 and "cut.pt: not a readable model file" in capsys.readouterr().err
    rc, _ = _sample(tmp_path, doc, model_path, "--solver", "magic")
    assert rc == 2 and "unknown solver 'magic'" in capsys.readouterr().err
    src = tmp_path / "in.json"
    rc = main(["sample", "--domain", "office_vanilla", "--input", str(src), "--output", str(tmp_path / "o.json"),
               "--model", str(model_path)])
    assert rc == 2 and "domain 'dinner_vanilla', not 'office_vanilla'" in capsys.readouterr().err


def test_console_script_exits_nonzero_without_traceback(tmp_path, model_path):
    src = tmp_path / "in.json"
    src.write_text(json.dumps({"scenes": [{"id": "s1", "objects": [dict(PLATE, category="teapot")]}]}))
    proc = subprocess.run([sys.executable, "-m", "lvdiffusor.cli", "sample", "--domain", "dinner_vanilla",
                           "--input", str(src), "--output", str(tmp_path / "o.json"), "--model", str(model_path)],
                          check=False, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and "scene s1: object 0: category 'teapot'" in proc.stderr
