"""The real MLflow server, looked at in a real headless browser: experiments and a metric appear."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
DRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
pytestmark = [pytest.mark.skipif(
    not (Path(CHROMIUM).exists() and Path(DRIVER).exists()),
    reason="Debian's chromium and chromium-driver are not installed (.ci/run installs them)",
), pytest.mark.slow]  # the MLflow server and a browser: about a minute


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture()
def store(tmp_path, monkeypatch):
    """A tracking store with two domain experiments, one run each with a metric."""
    from lvdiffusor.jobs import tracking

    monkeypatch.setenv("LVD_TRACKING", "1")
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    params = {"tracking": {"uri": str(tmp_path / "mlflow.db"), "artifacts": str(tmp_path / "art")}}
    for domain in ("dinner_lefthanded", "office_vanilla"):
        with tracking.stage_run("evaluate", domain, params, logged={}) as run:
            run.log_metrics({"coverage_mean_ours": 0.0123})
    (tmp_path / "params.yaml").write_text(f"tracking:\n  uri: {tmp_path / 'mlflow.db'}\n  artifacts: {tmp_path / 'art'}\n")
    return tmp_path


def test_experiments_and_metric_in_browser(store, monkeypatch):
    pytest.importorskip("selenium")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    from lvdiffusor.commands.ui import server_command

    monkeypatch.setenv("LVD_ROOT", str(store))
    port = free_port()
    cmd = server_command("127.0.0.1", port)
    server = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              env=dict(os.environ, MLFLOW_DISABLE_TELEMETRY="true"))
    base = f"http://127.0.0.1:{port}"
    try:
        for _ in range(120):  # bounded wait for the server
            try:
                urllib.request.urlopen(base + "/health", timeout=1)
                break
            except OSError:
                time.sleep(0.5)
        else:
            pytest.fail("mlflow server did not come up in 60 s")
        opts = webdriver.ChromeOptions()
        opts.binary_location = CHROMIUM
        for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                     "--disable-component-update", "--no-first-run", "--disable-sync", "--disable-dev-shm-usage",
                     f"--user-data-dir={store / 'chrome'}"):
            opts.add_argument(flag)
        driver = webdriver.Chrome(service=Service(DRIVER), options=opts)
        try:
            driver.set_page_load_timeout(60)
            driver.get(base + "/#/experiments")
            deadline = time.time() + 60
            while time.time() < deadline and "lvdiffusor-office_vanilla" not in driver.page_source:
                time.sleep(0.5)
            page = driver.page_source
            assert "lvdiffusor-dinner_lefthanded" in page and "lvdiffusor-office_vanilla" in page
            import mlflow

            client = mlflow.tracking.MlflowClient(tracking_uri=cmd[3])
            exp = client.get_experiment_by_name("lvdiffusor-dinner_lefthanded")
            run = client.search_runs([exp.experiment_id])[0]
            driver.get(f"{base}/#/experiments/{exp.experiment_id}/runs/{run.info.run_id}")
            deadline = time.time() + 60
            while time.time() < deadline and "coverage_mean_ours" not in driver.page_source:
                time.sleep(0.5)
            assert "coverage_mean_ours" in driver.page_source
        finally:
            driver.quit()
    finally:
        server.terminate()
        server.wait(timeout=30)
