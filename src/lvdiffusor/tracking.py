"""MLflow tracking (DESIGN.md section 6): a SQLite store at an absolute path, one experiment
per domain, one run per stage execution, tagged with the stage, git commit and DVC experiment.

Telemetry is off. Parallel writers (queued DVC experiments) can meet "database is locked", so
every call into the store is retried with backoff.
"""

from __future__ import annotations

import contextlib
import os
import random
import subprocess
import time
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, TypeVar

from lvdiffusor.config import flatten, repo_root

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
os.environ.setdefault("DO_NOT_TRACK", "true")

T = TypeVar("T")
_SECRET_HINTS = ("api_key", "secret", "token", "password")


def tracking_uri(params: Mapping | None = None, root: Path | None = None) -> str:
    """Returns the absolute sqlite:/// URI of the store ($MLFLOW_TRACKING_URI wins)."""
    if os.environ.get("MLFLOW_TRACKING_URI"):
        return os.environ["MLFLOW_TRACKING_URI"]
    root = _main_root(root or repo_root())
    rel = ((params or {}).get("tracking") or {}).get("uri", "mlflow.db")
    path = Path(rel) if Path(rel).is_absolute() else root / rel
    return f"sqlite:///{path.resolve()}"


def artifact_root(params: Mapping | None = None, root: Path | None = None) -> str:
    root = _main_root(root or repo_root())
    rel = ((params or {}).get("tracking") or {}).get("artifacts", "mlartifacts")
    path = Path(rel) if Path(rel).is_absolute() else root / rel
    return path.resolve().as_uri()


def _main_root(root: Path) -> Path:
    """Returns the main workspace for a queued experiment running in .dvc/tmp/exps/..."""
    parts = root.resolve().parts
    if ".dvc" in parts:
        i = parts.index(".dvc")
        if parts[i + 1 : i + 3] == ("tmp", "exps"):
            return Path(*parts[:i])
    return root


def _retry(fn: Callable[[], T], attempts: int = 8) -> T:
    for k in range(attempts):
        try:
            return fn()
        except Exception as err:  # mlflow wraps sqlite errors in its own classes
            if "locked" not in str(err).lower() or k == attempts - 1:
                raise
            time.sleep(min(0.2 * 2**k, 5.0) * (1 + random.random()))
    raise AssertionError("unreachable")


def git_commit(root: Path | None = None) -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root or repo_root(), capture_output=True, text=True, timeout=10
        )
        return out.stdout.strip() or "none"
    except (OSError, subprocess.SubprocessError):
        return "none"


def _public_params(params: Mapping) -> dict[str, Any]:
    """Returns flattened params without anything that looks like a secret value."""
    flat = flatten(params)
    return {
        k: v
        for k, v in flat.items()
        if not any(h in k.lower() for h in _SECRET_HINTS) or k.lower().endswith("_env")
    }


class Run:
    """A thin handle on the active MLflow run, with retries around every write."""

    def __init__(self, mlflow_module: Any):
        self._mlflow = mlflow_module

    def log_params(self, params: Mapping) -> None:
        flat = {k: str(v)[:500] for k, v in _public_params(params).items()}
        items = list(flat.items())
        for i in range(0, len(items), 100):
            chunk = dict(items[i : i + 100])
            _retry(lambda: self._mlflow.log_params(chunk))

    def log_metrics(self, metrics: Mapping[str, float], step: int | None = None) -> None:
        clean = {
            k.replace("@", "_"): float(v)
            for k, v in flatten(metrics).items()
            if isinstance(v, (int, float)) and not isinstance(v, bool)
        }
        if clean:
            _retry(lambda: self._mlflow.log_metrics(clean, step=step))

    def log_artifact(self, path: str | Path, artifact_path: str | None = None) -> None:
        if Path(path).exists():
            _retry(lambda: self._mlflow.log_artifact(str(path), artifact_path=artifact_path))

    def log_artifacts(self, folder: str | Path, artifact_path: str | None = None) -> None:
        if Path(folder).is_dir():
            _retry(lambda: self._mlflow.log_artifacts(str(folder), artifact_path=artifact_path))

    def set_tags(self, tags: Mapping[str, str]) -> None:
        _retry(lambda: self._mlflow.set_tags(dict(tags)))


class _NullRun(Run):
    """Used when tracking is switched off (LVD_TRACKING=0): every call does nothing."""

    def __init__(self) -> None:
        pass

    def log_params(self, params: Mapping) -> None:
        pass

    def log_metrics(self, metrics: Mapping[str, float], step: int | None = None) -> None:
        pass

    def log_artifact(self, path: str | Path, artifact_path: str | None = None) -> None:
        pass

    def log_artifacts(self, folder: str | Path, artifact_path: str | None = None) -> None:
        pass

    def set_tags(self, tags: Mapping[str, str]) -> None:
        pass


def experiment_name(domain: str | None) -> str:
    return f"lvdiffusor-{domain}" if domain else "lvdiffusor"


@contextlib.contextmanager
def stage_run(stage: str, domain: str | None, params: Mapping, logged: Mapping | None = None) -> Iterator[Run]:
    """Opens one MLflow run for a stage execution and logs `logged` (default: all params).

    Switched off with LVD_TRACKING=0, for library use outside the pipeline.
    """
    if os.environ.get("LVD_TRACKING", "1") == "0":
        yield _NullRun()
        return
    import mlflow

    mlflow.set_tracking_uri(tracking_uri(params))
    name = experiment_name(domain)

    def _experiment() -> str:
        exp = mlflow.get_experiment_by_name(name)
        if exp is not None:
            return exp.experiment_id
        try:
            return mlflow.create_experiment(name, artifact_location=f"{artifact_root(params)}/{name}")
        except Exception:
            exp = mlflow.get_experiment_by_name(name)  # another worker made it first
            if exp is None:
                raise
            return exp.experiment_id

    exp_id = _retry(_experiment)
    dvc_exp = os.environ.get("DVC_EXP_NAME", "")
    hydra_job = os.environ.get("LVD_HYDRA_JOB", "")
    run_name = f"{stage}-{dvc_exp}" if dvc_exp else stage
    if hydra_job:
        run_name += f"-job{hydra_job.split(':', 1)[0]}"
    active = _retry(lambda: mlflow.start_run(experiment_id=exp_id, run_name=run_name))
    run = Run(mlflow)
    status = "FAILED"
    try:
        run.set_tags(
            {
                "stage": stage,
                "domain": domain or "",
                "git_commit": git_commit(),
                "dvc_exp_name": dvc_exp,
                "hydra_job": hydra_job,
            }
        )
        run.log_params(logged if logged is not None else params)
        yield run
        status = "FINISHED"
    finally:
        _retry(lambda: mlflow.end_run(status=status))
        del active
