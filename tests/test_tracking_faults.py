"""Tracking when things go wrong (issue 11): store errors in one line, no run left RUNNING,
and `lvd ui` ending every process MLflow started."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from lvdiffusor.jobs import tracking


@pytest.fixture()
def params(tmp_path, monkeypatch):
    monkeypatch.setenv("LVD_TRACKING", "1")
    return {"tracking": {"uri": str(tmp_path / "mlflow.db"), "artifacts": str(tmp_path / "art")}}


def _runs(params, stage):
    import mlflow

    client = mlflow.MlflowClient(tracking.tracking_uri(params))
    exp = client.get_experiment_by_name("lvdiffusor-dinner_vanilla")
    return client, client.search_runs([exp.experiment_id], f"tags.stage = '{stage}'")


def test_a_store_error_is_one_line_without_sql():
    import sqlite3

    import sqlalchemy.exc

    err = sqlalchemy.exc.OperationalError("INSERT INTO runs (a, b) VALUES (?, ?)", ("x", "y"),
                                          sqlite3.OperationalError("attempt to write a readonly database"))
    with pytest.raises(tracking.TrackingError) as info:
        tracking._retry(lambda: (_ for _ in ()).throw(err))
    message = str(info.value)
    assert message.endswith("cannot be used: attempt to write a readonly database"), message
    assert "INSERT" not in message and "\n" not in message


def test_an_interrupted_run_is_failed_and_a_dead_ones_run_too(params):
    with pytest.raises(KeyboardInterrupt):
        with tracking.stage_run("evaluate", "dinner_vanilla", params, logged={}):
            os.kill(os.getpid(), signal.SIGTERM)  # handled as Ctrl-C while the run is open
            time.sleep(10)
    client, runs = _runs(params, "evaluate")
    assert [r.info.status for r in runs] == ["FAILED"]
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # restored
    # A run left RUNNING by a process that is gone (a SIGKILL), and one by a live process.
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    exp_id = runs[0].info.experiment_id
    tags = {"stage": "evaluate", "lvd.host": socket.gethostname()}
    gone = client.create_run(exp_id, tags=tags | {"lvd.pid": str(dead.pid)}).info.run_id
    alive = client.create_run(exp_id, tags=tags | {"lvd.pid": "1"}).info.run_id  # a parallel worker, say
    elsewhere = client.create_run(exp_id, tags=tags | {"lvd.pid": str(dead.pid), "lvd.host": "another-machine"}).info.run_id
    with tracking.stage_run("evaluate", "dinner_vanilla", params, logged={}):
        pass
    assert client.get_run(gone).info.status == "FAILED"
    assert client.get_run(alive).info.status == "RUNNING"
    assert client.get_run(elsewhere).info.status == "RUNNING"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow  # starts the MLflow server (tens of seconds)
def test_stopping_lvd_ui_ends_every_mlflow_process(params, tmp_path):
    """Ctrl-C (SIGINT, which the terminal sends to lvd ui but not to MLflow's own group);
    SIGTERM takes the same way."""
    psutil = pytest.importorskip("psutil")
    with tracking.stage_run("evaluate", "dinner_vanilla", params, logged={}) as run:
        run.log_metrics({"coverage_mean_ours": 0.0123})
    (tmp_path / "params.yaml").write_text(f"tracking:\n  uri: {tmp_path / 'mlflow.db'}\n  artifacts: {tmp_path / 'art'}\n")
    port = _free_port()
    lvd = Path(sys.executable).with_name("lvd")
    env = dict(os.environ, LVD_ROOT=str(tmp_path), MLFLOW_DISABLE_TELEMETRY="true")
    # A shell without job control starts background commands with SIGINT ignored, and Python then
    # keeps it ignored: lvd ui gets Ctrl-C's default, whatever the runner of the tests inherited.
    ui = subprocess.Popen([str(lvd), "ui", "--port", str(port)], env=env, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True,
                          preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        for _ in range(600):  # bounded wait for the server
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=1)
                break
            except OSError:
                assert ui.poll() is None, ui.stderr.read()
                time.sleep(0.2)
        else:
            raise AssertionError("the MLflow server never answered")
        family = psutil.Process(ui.pid).children(recursive=True)
        assert family, "mlflow runs as a child of lvd ui"
        group = family[0].pid
        assert os.getpgid(group) == group != os.getpgid(ui.pid)  # its own process group
        ui.send_signal(signal.SIGINT)
        assert ui.wait(timeout=120) == 0
        gone, alive = psutil.wait_procs(family, timeout=60)
        assert not alive, [p.cmdline() for p in alive]
        with pytest.raises(ProcessLookupError):
            os.killpg(group, 0)
    finally:
        if ui.poll() is None:
            ui.kill()
