"""`lvd sample` (DESIGN.md section 5): the output contract and one clear line for bad input."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from lvdiffusor.cli import main
from lvdiffusor.config import ConfigError

PLATE = {"category": "plate", "width": 0.26, "height": 0.26, "x": 0.1, "y": -0.05}
FORK = {"category": "fork", "width": 0.03, "height": 0.18}


def _sample(tmp_path, doc, model, *extra, raw: str | None = None):
    src = tmp_path / "in.json"
    src.write_text(raw if raw is not None else json.dumps(doc))
    out = tmp_path / "out.json"
    argv = ["sample", "--domain", "dinner_vanilla", "--input", str(src), "--num-samples", "3",
            "--output", str(out), "--model", str(model), "--solver", "heun", *extra]
    return main(argv), out


def test_samples_follow_the_contract(tmp_path, small_model_path, dinner, capsys):
    doc = {"scenes": [{"id": "s1", "objects": [PLATE, FORK]}, {"id": "s2", "objects": [FORK, PLATE, FORK]}]}
    rc, out = _sample(tmp_path, doc, small_model_path, "--seed", "4")
    assert rc == 0
    res = json.loads(out.read_text())
    assert [s["id"] for s in res["scenes"]] == ["s1", "s2"]
    for scene, given in zip(res["scenes"], doc["scenes"]):
        assert len(scene["samples"]) == 3
        for layout in scene["samples"]:
            assert [o["category"] for o in layout] == [o["category"] for o in given["objects"]]
            for o, g in zip(layout, given["objects"]):
                assert set(o) == {"category", "x", "y", "yaw"} and math.isfinite(o["x"])
                assert o["yaw"] == g.get("yaw", 0.0)  # positions only: each goal keeps its input yaw
                assert abs(o["x"]) + g["width"] / 2 <= dinner.ws.width / 2 + 1e-5
                assert abs(o["y"]) + g["height"] / 2 <= dinner.ws.height / 2 + 1e-5
    assert "2 scenes x 3 samples" in capsys.readouterr().out
    rc, out2 = _sample(tmp_path, doc, small_model_path, "--seed", "4")
    assert json.loads(out2.read_text()) == res  # seeded


def test_a_sample_keeps_each_objects_input_yaw(tmp_path, small_model_path):
    doc = {"scenes": [{"id": "s1", "objects": [PLATE, {**FORK, "yaw": 0.25}]}]}
    rc, out = _sample(tmp_path, doc, small_model_path)
    assert rc == 0
    layouts = json.loads(out.read_text())["scenes"][0]["samples"]
    assert {tuple(o["yaw"] for o in layout) for layout in layouts} == {(0.0, 0.25)}


def test_a_model_with_an_orientation_gives_each_goal_its_own_yaw(tmp_path, dinner):
    """Input with a yaw and without one alike: each goal's yaw is the model's, folded by the
    object's symmetry (a fork's modulo a half turn, a plate's 0), not the input's."""
    import torch
    from test_diffusion import SMALL

    from lvdiffusor.diffusion import new_model, save_model
    from lvdiffusor.diffusion.pose import symmetries_of

    torch.manual_seed(0)
    path = tmp_path / "turned.pt"
    save_model(path, new_model(dinner.name, dinner.categories, dinner.ws, dinner.max_objects,
                               dict(SMALL, orientation="embedded"), "cpu", symmetries=symmetries_of(dinner)))
    doc = {"scenes": [{"id": "s1", "objects": [PLATE, {**FORK, "yaw": 0.25}, FORK]}]}
    rc, out = _sample(tmp_path, doc, path)
    assert rc == 0
    layouts = json.loads(out.read_text())["scenes"][0]["samples"]
    forks = [o["yaw"] for layout in layouts for o in layout[1:]]
    assert all(layout[0]["yaw"] == 0.0 for layout in layouts)  # the plate is round
    assert all(-math.pi / 2 <= y < math.pi / 2 for y in forks) and len(set(forks)) == len(forks)
    assert 0.25 not in forks and 0.0 not in forks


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
    # issue 11: never a traceback, never a goal that sticks out of the table
    "wider than the workspace": ({"scenes": [{"id": "w", "objects": [FORK, dict(PLATE, width=0.95)]}]},
                                 ["scene w", "object 1", "plate of 0.95 m x 0.26 m", "0.9 m x 0.6 m workspace"]),
    "deeper than the workspace": ({"scenes": [{"id": "d", "objects": [dict(PLATE, height=1e30)]}]},
                                  ["scene d", "object 0", "1e+30 m", "0.9 m x 0.6 m workspace"]),
    "width 1e300": ({"scenes": [{"id": "s1", "objects": [dict(PLATE, width=1e300)]}]},
                    ["scene s1", "object 0", "'width'", "float32", "1e+300"]),
    "beyond float32": ({"scenes": [{"id": "s1", "objects": [dict(PLATE, x=3.5e38)]}]}, ["scene s1", "'x'", "float32"]),
    "401 digits": ({"scenes": [{"id": "s1", "objects": [dict(PLATE, width=10**400)]}]},
                   ["scene s1", "'width'", "an integer of 401 digits"]),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_gives_one_line_naming_scene_and_field(tmp_path, small_model_path, capsys, case):
    doc, needles = BAD[case]
    rc, out = _sample(tmp_path, doc, small_model_path)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and not out.exists()
    assert len(err.splitlines()) == 1 and err.startswith("lvd sample: error:")
    for needle in needles:
        assert needle in err, (needle, err)


def test_nan_and_bad_json(tmp_path, small_model_path, capsys):
    rc, _ = _sample(tmp_path, None, small_model_path,
                    raw='{"scenes": [{"id": "s1", "objects": [{"category": "plate", "width": 0.2, "height": 0.2, "x": NaN}]}]}')
    err = capsys.readouterr().err
    assert rc == 2 and "scene s1: object 0: field 'x' must be a finite number" in err
    rc, _ = _sample(tmp_path, None, small_model_path, raw='{"scenes": [')
    err = capsys.readouterr().err
    assert rc == 2 and "in.json: not valid JSON" in err


def test_missing_truncated_and_foreign_model(tmp_path, small_model_path, capsys):
    doc = {"scenes": [{"id": "s1", "objects": [PLATE]}]}
    rc, _ = _sample(tmp_path, doc, tmp_path / "absent.pt")
    assert rc == 2 and "absent.pt: model file not found" in capsys.readouterr().err
    cut = tmp_path / "cut.pt"
    cut.write_bytes(small_model_path.read_bytes()[:1000])
    rc, _ = _sample(tmp_path, doc, cut)
    assert rc == 2 and "cut.pt: not a readable model file" in capsys.readouterr().err
    rc, _ = _sample(tmp_path, doc, small_model_path, "--solver", "magic")
    assert rc == 2 and "unknown solver 'magic'" in capsys.readouterr().err
    src = tmp_path / "in.json"
    rc = main(["sample", "--domain", "office_vanilla", "--input", str(src), "--output", str(tmp_path / "o.json"),
               "--model", str(small_model_path)])
    assert rc == 2 and "domain 'dinner_vanilla', not 'office_vanilla'" in capsys.readouterr().err


def test_console_script_exits_nonzero_without_traceback(tmp_path, small_model_path):
    src = tmp_path / "in.json"
    src.write_text(json.dumps({"scenes": [{"id": "s1", "objects": [dict(PLATE, category="teapot")]}]}))
    proc = subprocess.run([sys.executable, "-m", "lvdiffusor.cli", "sample", "--domain", "dinner_vanilla",
                           "--input", str(src), "--output", str(tmp_path / "o.json"), "--model", str(small_model_path)],
                          check=False, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and "scene s1: object 0: category 'teapot'" in proc.stderr


@pytest.mark.parametrize("args, needle", [
    (["--seed", str(2**70)], "--seed must be 0 to 2**63 - 1"),
    (["--seed", "-1"], "--seed must be 0 to 2**63 - 1"),
    (["--num-samples", "1000000000"], "--num-samples must be 1 to 10,000"),
    (["--num-samples", "0"], "--num-samples must be 1 to 10,000"),
])
def test_out_of_range_arguments_are_one_line(tmp_path, small_model_path, capsys, args, needle):
    doc = {"scenes": [{"id": "s1", "objects": [PLATE]}]}
    rc, out = _sample(tmp_path, doc, small_model_path, *args)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and not out.exists() and len(err.splitlines()) == 1 and needle in err, err


def test_deep_nesting_and_endless_digits_are_one_line(tmp_path, small_model_path, capsys):
    for raw, needle in (("[" * 100_000 + "]" * 100_000, "not valid JSON: nested too deeply"),
                        ('{"scenes": [{"id": "s", "objects": [{"width": 1' + "0" * 5000 + "}]}]}",
                         "not valid JSON: Exceeds the limit (4300 digits)")):
        rc, out = _sample(tmp_path, None, small_model_path, raw=raw)
        err = capsys.readouterr().err.strip()
        assert rc == 2 and not out.exists() and len(err.splitlines()) == 1 and needle in err, err


def test_many_layouts_are_drawn_in_bounded_batches(tmp_path, small_model_path, monkeypatch, capsys):
    """The layouts go to the solver BATCH_LAYOUTS at a time and to the file one scene at a time."""
    from lvdiffusor.commands import sample
    from lvdiffusor.diffusion import goals

    monkeypatch.setattr(sample, "BATCH_LAYOUTS", 7)
    calls = []
    real = goals.draw_goals

    def counting(model, scenes, k, *args, **kwargs):
        calls.append(len(scenes) * k)
        return real(model, scenes, k, *args, **kwargs)

    monkeypatch.setattr(goals, "draw_goals", counting)
    monkeypatch.setattr("lvdiffusor.diffusion.draw_goals", counting)
    doc = {"scenes": [{"id": f"s{i}", "objects": [PLATE, FORK][: 1 + i % 2]} for i in range(5)]}
    rc, out = _sample(tmp_path, doc, small_model_path, "--seed", "9")
    assert rc == 0 and calls == [6, 6, 3]  # 2 scenes x 3 samples, 2 x 3, 1 x 3
    res = json.loads(out.read_text())
    assert [s["id"] for s in res["scenes"]] == [s["id"] for s in doc["scenes"]]
    assert all(len(s["samples"]) == 3 for s in res["scenes"])
    assert out.read_text() == json.dumps(res, indent=2, sort_keys=True) + "\n"  # the format of write_json
    assert "5 scenes x 3 samples" in capsys.readouterr().out
    # One batch is one call of the old code: the same bytes as without batching.
    monkeypatch.setattr(sample, "BATCH_LAYOUTS", 10_000)
    first = json.loads(_sample(tmp_path, {"scenes": doc["scenes"][:2]}, small_model_path, "--seed", "9")[1].read_text())
    assert first["scenes"][0] == res["scenes"][0] and first["scenes"][1] == res["scenes"][1]


def test_another_solver_keeps_the_guidance_and_threads_of_params():
    """`--solver rk45` when params.yaml samples with heun: rk45's own settings from conf/sampler/,
    and the guidance and threads every solver shares from params.yaml (they were dropped, which
    made the goals unguided and the sampling stall on a loaded machine)."""
    import argparse

    from omegaconf import OmegaConf

    from lvdiffusor.commands.sample import _solver
    from lvdiffusor.config import load_params, repo_root

    params = load_params(None)
    assert params.sampler.name != "rk45"
    name, options = _solver(argparse.Namespace(solver="rk45", params=None))
    assert name == "rk45" and options["rtol"] == OmegaConf.load(repo_root() / "conf" / "sampler" / "rk45.yaml").rtol
    assert options["guidance"] == OmegaConf.to_container(params.sampler.guidance)
    assert options["num_threads"] == params.sampler.num_threads == 1
    # the sampler group composed alone gives what the whole config gives for it
    from lvdiffusor.config import compose, to_dict

    whole = to_dict(compose(["sampler=rk45"])["sampler"])
    assert options == {k: v for k, v in whole.items() if k != "name"}
    from lvdiffusor.diffusion.sampler_config import SHARED_SAMPLER_KEYS

    assert {"num_threads", "temperature", "prior", "guidance"} <= set(SHARED_SAMPLER_KEYS)
    with pytest.raises(ConfigError, match=r"^unknown solver '\.\./sampler/heun'"):  # not a solver name: no file is read
        _solver(argparse.Namespace(solver="../sampler/heun", params=None))


def test_another_solver_keeps_the_temperature_of_params(tmp_path):
    """The temperature is shared by every solver: `--solver rk45` samples at params.yaml's, not at
    the 1.0 of conf/sampler/_common.yaml."""
    import argparse

    from omegaconf import OmegaConf

    from lvdiffusor.commands.sample import _solver
    from lvdiffusor.config import repo_root

    params = OmegaConf.load(repo_root() / "params.yaml")
    params.sampler.temperature = 0.55
    path = tmp_path / "params.yaml"
    OmegaConf.save(params, path)
    name, options = _solver(argparse.Namespace(solver="rk45", params=path))
    assert name == "rk45" and options["temperature"] == 0.55 and "rtol" in options
