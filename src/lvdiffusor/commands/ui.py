"""`lvd ui`: the MLflow UI on this project's store (one experiment per domain, a run per stage)."""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

from lvdiffusor.config import load_params, to_dict
from lvdiffusor.errors import LvdError
from lvdiffusor.jobs.tracking import artifact_root, tracking_uri
from lvdiffusor.procgroup import stop_group

NAME = "ui"
HELP = "serve the MLflow UI of this project's tracking store on localhost"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=5000)


def server_command(host: str, port: int) -> list[str]:
    """Returns the `mlflow server` command line for this project's store."""
    params = to_dict(load_params())
    uri = tracking_uri(params)
    if uri.startswith("sqlite:///") and not Path(uri[len("sqlite:///"):]).exists():
        raise LvdError(f"no tracking store at {uri[len('sqlite:///'):]}: run a stage (dvc repro) first")
    mlflow = Path(sys.executable).with_name("mlflow")
    return [
        str(mlflow) if mlflow.exists() else "mlflow",
        "server",
        "--backend-store-uri", uri,
        "--default-artifact-root", artifact_root(params),
        "--host", host,
        "--port", str(port),
        "--workers", "1",
    ]


def run(args: argparse.Namespace) -> int:
    cmd = server_command(args.host, args.port)
    print(f"MLflow UI at http://{args.host}:{args.port}  (store {cmd[3]})", flush=True)
    env = dict(os.environ, MLFLOW_DISABLE_TELEMETRY="true")
    # Its own process group, so that stopping `lvd ui` ends every process mlflow started
    # (gunicorn or uvicorn workers, the job consumers), not only the first.
    proc = subprocess.Popen(cmd, env=env, start_new_session=True)

    def terminate(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(signal.Signals(signum).name)

    previous = signal.signal(signal.SIGTERM, terminate)
    try:
        return proc.wait()
    except KeyboardInterrupt:
        print("lvd ui: stopping the MLflow server", file=sys.stderr)
        return 0
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second signal must not cut the cleanup short
        stop_group(proc)
        signal.signal(signal.SIGTERM, previous)
