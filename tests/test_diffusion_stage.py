"""Stage `train` and `lvd train --resume` on a small synthetic dataset file: the outputs dvc.yaml
names, the loss curve, MLflow logging (params, per-round losses, the model artifact), the model
file as a pure function of its inputs, and `lvd sample` finding the model at its default path."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys

import pyarrow as pa
import pytest
import torch
from omegaconf import OmegaConf

from lvdiffusor.data import layout_schema, scenes_to_frame, write_table
from lvdiffusor.diffusion import synthetic_scenes

ROOT_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def workspace(tmp_path_factory, params, dinner):
    root = tmp_path_factory.mktemp("repo")
    cfg = OmegaConf.to_container(params, resolve=True)
    cfg["model"].update(hidden=32, category_embedding=8, time_embedding=16)
    cfg["train"].update(epochs=2, batch_size=16, val_every_steps=1)
    (root / "params.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create(cfg)))
    scenes = synthetic_scenes(dinner, 24, 0, "tr") + synthetic_scenes(dinner, 6, 1, "va")
    split = {s.id: ("train" if s.id.startswith("tr") else "val") for s in scenes}
    for variant in ("full", "no_llm", "no_vlm"):
        df = scenes_to_frame(scenes, dinner.name, split)
        df["variant"] = variant
        write_table(df, root / "data" / dinner.name / "dataset" / f"{variant}.parquet", layout_schema({"variant": pa.string()}))
    return root


def test_stage_writes_exactly_its_outputs_and_logs_to_mlflow(workspace):
    env = dict(os.environ, LVD_ROOT=str(workspace), LVD_TRACKING="1",
               MLFLOW_TRACKING_URI=f"sqlite:///{workspace / 'mlflow.db'}")
    proc = subprocess.run([sys.executable, os.path.join(ROOT_DIR, "stages", "train.py"), "--domain", "dinner_vanilla",
                           "--variant", "full", "--seed", "0", "--params", str(workspace / "params.yaml")],
                          check=False, capture_output=True, text=True, env=env, cwd=workspace, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert lines[-1] == "train dinner_vanilla: 1 model" and lines[-2].startswith("train dinner_vanilla/full: 2 epochs")
    model = workspace / "models" / "dinner_vanilla" / "full" / "seed0.pt"
    rec = torch.load(model, weights_only=True)
    assert rec["domain"] == "dinner_vanilla" and rec["train_state"]["epoch"] == 2
    assert "seconds" not in rec["metrics"] and "scenes_per_s" not in rec["metrics"]  # no wall clock in the file
    metrics = json.loads((workspace / "reports" / "domains" / "dinner_vanilla" / "train" / "full_seed0.json").read_text())
    for key in ("train_loss", "val_loss", "epochs", "steps", "seconds", "scenes_per_s", "parameters", "seed"):
        assert metrics[key] is not None, key
    assert metrics["steps"] == 4 and metrics["epochs"] == 2
    with open(workspace / "reports" / "domains" / "dinner_vanilla" / "loss" / "full_seed0.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["step", "epoch", "train_loss", "val_loss"] and [r["step"] for r in rows] == ["1", "2", "3", "4"]
    assert float(rows[-1]["val_loss"]) == pytest.approx(metrics["val_loss"], rel=1e-4)

    import mlflow

    mlflow.set_tracking_uri(env["MLFLOW_TRACKING_URI"])
    client = mlflow.MlflowClient()
    exp = client.get_experiment_by_name("lvdiffusor-dinner_vanilla")
    (run,) = client.search_runs([exp.experiment_id])
    lr = OmegaConf.load(workspace / "params.yaml").train.lr
    assert float(run.data.params["train.lr"]) == lr and run.data.params["variant"] == "full"
    assert run.data.params["train_seed"] == "0"
    history = client.get_metric_history(run.info.run_id, "val_loss")
    assert sorted(m.step for m in history) == [1, 2, 3, 4]
    assert [a.path for a in client.list_artifacts(run.info.run_id, "model")] == ["model/seed0.pt"]
    # The dataset it trained on is the run's input, with the md5 DVC records for that file as its digest.
    from dvc_data.hashfile.hash import file_md5

    (inp,) = client.get_run(run.info.run_id).inputs.dataset_inputs
    dataset = workspace / "data" / "dinner_vanilla" / "dataset" / "full.parquet"
    assert inp.dataset.name == "dinner_vanilla/full" and inp.dataset.digest == file_md5(str(dataset))
    assert [t.value for t in inp.tags if t.key == "mlflow.data.context"] == ["training"]
    assert json.loads(inp.dataset.source)["uri"].endswith("data/dinner_vanilla/dataset/full.parquet")


def test_training_twice_gives_the_same_model_file_bytes(workspace, tmp_path, params, dinner):
    from lvdiffusor.jobs.train import train_variant
    from lvdiffusor.paths import Paths

    cfg = OmegaConf.load(workspace / "params.yaml")
    paths = Paths(workspace, dinner.name)
    files = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        train_variant(cfg, dinner, paths.dataset("full"), out / "m.pt", out / "m.json", out / "loss.csv", "full", seed=5)
        files.append(out)
    assert (files[0] / "m.pt").read_bytes() == (files[1] / "m.pt").read_bytes()
    assert (files[0] / "loss.csv").read_bytes() == (files[1] / "loss.csv").read_bytes()


def test_lvd_train_resumes_and_lvd_sample_finds_the_model(workspace, monkeypatch, capsys):
    from lvdiffusor.cli import main

    stage_model = workspace / "models" / "dinner_vanilla" / "full" / "seed0.pt"
    if not stage_model.exists():
        pytest.skip("needs the stage test's model")
    monkeypatch.setenv("LVD_ROOT", str(workspace))
    monkeypatch.setenv("LVD_TRACKING", "0")
    params = workspace / "params.yaml"
    cfg = OmegaConf.load(params)
    cfg.train.epochs = 3
    more = workspace / "params3.yaml"
    more.write_text(OmegaConf.to_yaml(cfg))
    assert main(["train", "--domain", "dinner_vanilla", "--variant", "full", "--seed", "0", "--resume",
                 "--params", str(more)]) == 0
    assert "3 epochs, 6 steps" in capsys.readouterr().out
    rows = (workspace / "reports" / "domains" / "dinner_vanilla" / "loss" / "full_seed0.csv").read_text().splitlines()
    assert len(rows) == 7  # header + steps 1..6, the first four carried over from the checkpoint
    src = workspace / "scenes.json"
    src.write_text(json.dumps({"scenes": [{"id": "a", "objects": [
        {"category": "plate", "width": 0.26, "height": 0.26}, {"category": "fork", "width": 0.03, "height": 0.18}]}]}))
    out = workspace / "goals.json"
    assert main(["sample", "--domain", "dinner_vanilla", "--input", str(src), "--num-samples", "2",
                 "--output", str(out), "--params", str(params)]) == 0
    assert len(json.loads(out.read_text())["scenes"][0]["samples"]) == 2
    missing = workspace / "data" / "dinner_vanilla" / "dataset" / "no_vlm.parquet"
    missing.rename(missing.with_suffix(".away"))
    try:
        assert main(["train", "--domain", "dinner_vanilla", "--variant", "no_vlm", "--params", str(more)]) == 2
    finally:
        missing.with_suffix(".away").rename(missing)
    assert "no_vlm.parquet: not found" in capsys.readouterr().err


def test_every_variant_and_seed_in_workers_gives_the_in_process_bytes(workspace, tmp_path):
    """The whole stage (full with 2 seeds, each ablation with the first: ablation_seed_count 1) in
    2 worker processes writes the same model files as in this process, and logs one MLflow run per
    model (checked in the workers' run, where runs are logged from the parent as results come in;
    the in-process run is untracked)."""
    import shutil

    import mlflow

    cfg = OmegaConf.load(workspace / "params.yaml")
    cfg.seeds = [0, 1]
    cfg.ablation_seed_count = 1
    trained = [("full", 0), ("full", 1), ("no_llm", 0), ("no_vlm", 0)]
    models = {}
    for workers in ("1", "2"):
        root = tmp_path / f"w{workers}"
        shutil.copytree(workspace / "data", root / "data")
        (root / "params.yaml").write_text(OmegaConf.to_yaml(cfg))
        tracked = workers == "2"
        env = dict(os.environ, LVD_ROOT=str(root), LVD_TRACKING="1" if tracked else "0", LVD_WORKERS=workers,
                   MLFLOW_TRACKING_URI=f"sqlite:///{root / 'mlflow.db'}")
        proc = subprocess.run([sys.executable, os.path.join(ROOT_DIR, "stages", "train.py"), "--domain", "dinner_vanilla",
                               "--params", str(root / "params.yaml")],
                              check=False, capture_output=True, text=True, env=env, cwd=root, timeout=600)
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout.strip().splitlines()[-1] == "train dinner_vanilla: 4 models"
        files = sorted((root / "models" / "dinner_vanilla").rglob("*.pt"))
        assert [f.relative_to(root / "models").as_posix() for f in files] == [
            f"dinner_vanilla/{v}/seed{s}.pt" for v, s in trained]
        models[workers] = {f.relative_to(root).as_posix(): f.read_bytes() for f in files}
        assert sorted(p.name for p in (root / "reports" / "domains" / "dinner_vanilla" / "loss").glob("*.csv")) == [
            f"{v}_seed{s}.csv" for v, s in trained]
        if not tracked:
            assert not (root / "mlflow.db").exists()
            continue
        mlflow.set_tracking_uri(env["MLFLOW_TRACKING_URI"])
        client = mlflow.MlflowClient()
        runs = client.search_runs([client.get_experiment_by_name("lvdiffusor-dinner_vanilla").experiment_id])
        assert sorted((r.data.params["variant"], r.data.params["train_seed"]) for r in runs) == [
            (v, str(s)) for v, s in trained]
        assert all(r.info.status == "FINISHED" for r in runs)
        assert sorted((r.data.params["variant"], [i.dataset.name for i in client.get_run(r.info.run_id).inputs.dataset_inputs])
                      for r in runs) == [(v, [f"dinner_vanilla/{v}"]) for v, _ in trained]
    assert models["1"] == models["2"]
