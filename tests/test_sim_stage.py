"""The `execute` stage and `lvd execute` end to end, on a hand-made test split and an
untrained model (its goals are arbitrary but inside the workspace, which is all they need)."""

from __future__ import annotations

import json

import pandas as pd
import pytest
import torch

from lvdiffusor.config import to_dict
from lvdiffusor.data import write_table
from lvdiffusor.dataset_variants import DATASET_SCHEMA
from lvdiffusor.diffusion import new_model, save_model
from lvdiffusor.paths import Paths


@pytest.fixture(scope="module")
def tiny_repo(tmp_path_factory, params, dinner):
    root = tmp_path_factory.mktemp("repo")
    paths = Paths(root, dinner.name)
    rows = []
    for s, objs in enumerate([[("plate", 0.26, 0.26), ("fork", 0.03, 0.18)], [("bowl", 0.16, 0.16)]]):
        for k, (c, w, h) in enumerate(objs):
            rows.append({"scene_id": f"test{s}", "domain": dinner.name, "split": "test", "object_index": k,
                         "category": c, "width": w, "height": h, "x": 0.0, "y": 0.0, "yaw": 0.0, "variant": "full",
                         "source": "refined", "prompt": "p", "seed": s, "image_path": "", "backends": "{}",
                         "removed": "[]", "moved": "[]"})
    write_table(pd.DataFrame(rows), paths.dataset("full"), DATASET_SCHEMA)
    torch.manual_seed(0)
    from lvdiffusor.diffusion.pose import symmetries_of

    model = new_model(dinner.name, dinner.categories, dinner.ws, dinner.max_objects, to_dict(params["model"]), "cpu",
                      symmetries=symmetries_of(dinner))  # the default model: it holds each object's yaw
    save_model(paths.model("full"), model)
    return paths


def test_stage_writes_metrics_and_images(tiny_repo, params, dinner):
    import lvdiffusor.jobs.execute as stage

    metrics = stage.execute(params, dinner, tiny_repo)
    assert metrics["scenes"] + metrics["rejected_scenes"] == 2
    assert metrics["objects"] == 3 and 0.0 <= metrics["success_rate"] <= 1.0
    written = json.loads((tiny_repo.reports / "execution.json").read_text())
    assert written["success_rate"] == metrics["success_rate"]
    sim = params["sim"]
    assert (written["success_tolerance_m"], written["success_yaw_tolerance_deg"]) == (
        sim["success_tolerance"], sim["success_yaw_tolerance_deg"])
    folder = tiny_repo.reports / "execution"
    assert (folder / "test0_before.png").exists() and (folder / "test0_after.png").exists()
    assert (folder / "episode.gif").stat().st_size > 1000
    assert "episodes/min" in stage.summary_line(dinner.name, metrics)


def test_cli_executes_a_users_scene(tiny_repo, tmp_path, capsys):
    from lvdiffusor.cli import main

    scenes = {"scenes": [{"id": "mine", "objects": [
        {"category": "plate", "width": 0.26, "height": 0.26, "x": -0.25, "y": 0.0},
        {"category": "knife", "width": 0.02, "height": 0.21, "x": 0.3, "y": 0.0}]}]}
    src = tmp_path / "scenes.json"
    src.write_text(json.dumps(scenes))
    out = tmp_path / "result.json"
    code = main(["execute", "--domain", "dinner_vanilla", "--input", str(src), "--output", str(out),
                 "--model", str(tiny_repo.model("full")), "--seed", "1"])
    assert code == 0, capsys.readouterr().err
    result = json.loads(out.read_text())
    objs = result["scenes"][0]["objects"]
    assert [o["category"] for o in objs] == ["plate", "knife"]
    assert {"error", "success", "reason", "final_x", "goal_x"} <= set(objs[0])
    assert "mine:" in capsys.readouterr().out


def test_bench_prints_episodes_per_minute(capsys):
    from lvdiffusor.bench.sim import main

    assert main(["--domain", "dinner_vanilla", "--episodes", "1"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert "episodes/min" in out[0]
    row = out[1].split()
    assert row[0] == "dinner_vanilla" and float(row[2]) > 0
