"""MLflow tracking: an absolute SQLite store, one experiment per domain, tags, no secrets."""

from __future__ import annotations

from pathlib import Path

import pytest

from lvdiffusor.jobs import tracking


def test_uri_is_absolute_and_resolves_queued_experiments(tmp_path):
    uri = tracking.tracking_uri({"tracking": {"uri": "mlflow.db"}}, root=tmp_path)
    assert uri == f"sqlite:///{(tmp_path / 'mlflow.db').resolve()}"
    queued = tmp_path / ".dvc" / "tmp" / "exps" / "run" / "abc123"
    queued.mkdir(parents=True)
    assert tracking.tracking_uri({}, root=queued) == uri


def test_secrets_are_not_logged():
    flat = tracking._public_params({"llm": {"api_key": "sk-123", "api_key_env": "OPENAI_API_KEY", "model": "m"}})
    assert "llm.api_key" not in flat
    assert flat["llm.api_key_env"] == "OPENAI_API_KEY"
    assert flat["llm.model"] == "m"


def test_retry_gives_up_on_other_errors():
    calls = []

    def fails():
        calls.append(1)
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        tracking._retry(fails)
    assert len(calls) == 1


def test_retry_survives_locked_database():
    calls = []

    def flaky():
        calls.append(1)
        if len(calls) < 3:
            raise RuntimeError("sqlite3.OperationalError: database is locked")
        return "ok"

    assert tracking._retry(flaky) == "ok"
    assert len(calls) == 3


def test_stage_run_logs_to_sqlite(tmp_path, monkeypatch):
    mlflow = pytest.importorskip("mlflow")
    monkeypatch.setenv("LVD_TRACKING", "1")
    monkeypatch.setenv("LVD_ROOT", str(tmp_path))
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.setenv("DVC_EXP_NAME", "exp-1")
    params = {"tracking": {"uri": "mlflow.db", "artifacts": "mlartifacts"}, "train": {"lr": 2e-4}}
    art = tmp_path / "fig.txt"
    art.write_text("x")
    with tracking.stage_run("train_full", "dinner_vanilla", params) as run:  # not a dvc.yaml stage: all params
        run.log_metrics({"loss": 0.5, "nested": {"acc": 1}}, step=0)
        run.log_artifact(art)
    client = mlflow.tracking.MlflowClient(tracking_uri=f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp = client.get_experiment_by_name("lvdiffusor-dinner_vanilla")
    runs = client.search_runs([exp.experiment_id])
    assert len(runs) == 1
    r = runs[0]
    assert r.info.run_name == "train_full-exp-1"
    assert r.data.tags["stage"] == "train_full" and r.data.tags["dvc_exp_name"] == "exp-1"
    assert r.data.params["train.lr"] == "0.0002"
    assert r.data.metrics == {"loss": 0.5, "nested.acc": 1.0}
    assert [a.path for a in client.list_artifacts(r.info.run_id)] == ["fig.txt"]
    assert Path(tmp_path / "mlflow.db").exists()


def test_every_stage_logs_exactly_what_dvc_yaml_declares(params):
    """One declaration: the params of a stage's MLflow run are the keys dvc.yaml lists for it."""
    import yaml

    from lvdiffusor.config import declared_params, flatten, select_params

    from lvdiffusor.jobs.code import STAGE as CODE_STAGE

    stages = yaml.safe_load((Path(__file__).resolve().parents[1] / "dvc.yaml").read_text())["stages"]
    assert "params" not in stages[CODE_STAGE], "stage code reads no params and logs no run"
    for stage in set(stages) - {CODE_STAGE}:
        keys = declared_params(stage, "office_lefthanded")
        assert keys and all("${" not in k for k in keys), stage
        flat = flatten(select_params(params, keys))
        for key in flat:
            assert any(key == k or key.startswith(k + ".") for k in keys), (stage, key)
        for k in keys:  # an empty mapping (office has no companions) has no leaf to log
            empty = select_params(params, [k]) == _nest(k, {})
            assert empty or any(f == k or f.startswith(k + ".") for f in flat), (stage, k)


def test_stage_run_logs_the_declared_params_and_extras(tmp_path, monkeypatch, params):
    mlflow = pytest.importorskip("mlflow")
    from lvdiffusor.config import declared_params, flatten, select_params, to_dict

    monkeypatch.setenv("LVD_TRACKING", "1")
    monkeypatch.setenv("LVD_ROOT", str(tmp_path))
    cfg = {**to_dict(params), "tracking": {"uri": "mlflow.db", "artifacts": "mlartifacts"}}
    with tracking.stage_run("detect", "dinner_vanilla", cfg, extra={"shard": "1/2"}):
        pass
    client = mlflow.tracking.MlflowClient(tracking_uri=f"sqlite:///{tmp_path / 'mlflow.db'}")
    (r,) = client.search_runs([client.get_experiment_by_name("lvdiffusor-dinner_vanilla").experiment_id])
    expected = flatten(select_params(cfg, declared_params("detect", "dinner_vanilla")))
    assert set(r.data.params) == set(expected) | {"shard"}
    assert r.data.params["vlm.name"] == params.vlm.name and "vlm.errors.sloppy" not in r.data.params
    assert r.data.params["shard"] == "1/2"
    assert "domains.dinner_vanilla.kl_pairs" not in r.data.params  # detect does not read it


def test_select_params_names_a_missing_key(params):
    from lvdiffusor.config import ConfigError, select_params

    assert select_params(params, ["eval.num_samples"]) == {"eval": {"num_samples": params.eval.num_samples}}
    with pytest.raises(ConfigError, match="'eval.nope'"):
        select_params(params, ["eval.nope"])
    with pytest.raises(ConfigError, match="'train.lr.x'"):
        select_params({"train": {"lr": 1e-3}}, ["train.lr.x"])


def _nest(key: str, value):
    for part in reversed(key.split(".")):
        value = {part: value}
    return value


def test_a_dataset_logged_by_two_runs_at_once_links_both(tmp_path, monkeypatch):
    """The race of a queued sweep with two workers: both runs insert the same dataset row, and the
    later insert fails on MLflow's unique constraint; another try links the run to the row."""
    mlflow = pytest.importorskip("mlflow")
    import pandas as pd
    from mlflow.exceptions import MlflowException

    from lvdiffusor.jobs.train import log_dataset

    monkeypatch.setenv("LVD_TRACKING", "1")
    monkeypatch.setenv("LVD_ROOT", str(tmp_path))
    params = {"tracking": {"uri": "mlflow.db", "artifacts": "mlartifacts"}}
    data = tmp_path / "full.parquet"
    pd.DataFrame({"scene_id": ["a"], "x": [0.1]}).to_parquet(data)
    with tracking.stage_run("train_full", "dinner_vanilla", params, logged={}) as first:
        log_dataset(first, data, "dinner_vanilla", "full")
    real = mlflow.log_input
    calls = []

    def racing(*args, **kwargs):  # the other worker's insert landed first
        calls.append(1)
        if len(calls) == 1:
            raise MlflowException("(sqlite3.IntegrityError) UNIQUE constraint failed: "
                                  "datasets.experiment_id, datasets.name, datasets.digest")
        return real(*args, **kwargs)

    monkeypatch.setattr(mlflow, "log_input", racing)
    with tracking.stage_run("train_full", "dinner_vanilla", params, logged={}) as second:
        log_dataset(second, data, "dinner_vanilla", "full")
    assert len(calls) == 2
    client = mlflow.tracking.MlflowClient(tracking_uri=f"sqlite:///{tmp_path / 'mlflow.db'}")
    runs = client.search_runs([client.get_experiment_by_name("lvdiffusor-dinner_vanilla").experiment_id])
    assert [[i.dataset.name for i in r.inputs.dataset_inputs] for r in runs] == [["dinner_vanilla/full"]] * 2
    calls.clear()
    monkeypatch.setattr(mlflow, "log_input", lambda *a, **k: calls.append(1) or (_ for _ in ()).throw(
        MlflowException("(sqlite3.OperationalError) disk I/O error")))
    with pytest.raises(tracking.TrackingError, match="disk I/O"):  # any other store error is not retried
        with tracking.stage_run("train_full", "dinner_vanilla", params, logged={}) as third:
            log_dataset(third, data, "dinner_vanilla", "full")
    assert len(calls) == 1


def test_logging_a_dataset_with_integer_columns_prints_no_schema_hint(tmp_path, monkeypatch):
    """MLflow infers the schema when the input is logged and warns about integer columns once per
    stage; the dataset tables have them (counts, indices), so the hint was noise in every repro."""
    pytest.importorskip("mlflow")
    import warnings

    import pandas as pd

    monkeypatch.setenv("LVD_TRACKING", "1")
    monkeypatch.setenv("LVD_ROOT", str(tmp_path))
    params = {"tracking": {"uri": "mlflow.db", "artifacts": "mlartifacts"}}
    data = tmp_path / "full.parquet"
    pd.DataFrame({"scene_id": ["a", "b"], "object_index": [0, 1], "x": [0.1, 0.2]}).to_parquet(data)
    with tracking.stage_run("dataset", "dinner_vanilla", params, logged={}) as run:
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            run.log_dataset(data, "dinner_vanilla/full")
    assert not [w for w in seen if "Inferred schema" in str(w.message)]


_OPEN_AT = """
import sys, time
from lvdiffusor.jobs import tracking
time.sleep(max(0.0, float(sys.argv[1]) - time.time()))
with tracking.stage_run("prompts", "dinner_vanilla", {"tracking": {"uri": "mlflow.db"}}, logged={"k": sys.argv[2]}):
    pass
"""


def test_processes_that_open_a_fresh_store_at_once_all_get_their_run(tmp_path):
    """MLflow makes and migrates a new store's tables on first use; two processes doing so at once
    collide ("duplicate column name"), which a stage and the reader beside it once did."""
    import os
    import subprocess
    import sys
    import time

    mlflow = pytest.importorskip("mlflow")
    env = {**os.environ, "LVD_TRACKING": "1", "LVD_ROOT": str(tmp_path), "MLFLOW_DISABLE_TELEMETRY": "true"}
    env.pop("MLFLOW_TRACKING_URI", None)
    at = time.time() + 15  # past every process's imports, so they reach the fresh store together
    procs = [subprocess.Popen([sys.executable, "-c", _OPEN_AT, str(at), str(k)], cwd=tmp_path, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for k in range(4)]
    errors = [p.communicate(timeout=300)[1] for p in procs]
    assert [p.returncode for p in procs] == [0] * 4, errors
    client = mlflow.tracking.MlflowClient(tracking_uri=f"sqlite:///{tmp_path / 'mlflow.db'}")
    runs = client.search_runs([client.get_experiment_by_name("lvdiffusor-dinner_vanilla").experiment_id])
    assert sorted(r.data.params["k"] for r in runs) == ["0", "1", "2", "3"]
