"""`lvd ui`: the MLflow UI on this project's store (one experiment per domain, a run per stage)."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

from lvdiffusor.config import load_params, to_dict
from lvdiffusor.errors import LvdError
from lvdiffusor.tracking import artifact_root, tracking_uri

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
    print(f"MLflow UI at http://{args.host}:{args.port}  (store {cmd[3]})")
    env = dict(os.environ, MLFLOW_DISABLE_TELEMETRY="true")
    return subprocess.call(cmd, env=env)
