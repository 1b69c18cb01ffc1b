"""MLflow tracking (DESIGN.md section 6): a SQLite store at an absolute path, one experiment
per domain, one run per stage execution, tagged with the stage, git commit and DVC experiment.

Telemetry is off. Parallel writers (queued DVC experiments) can meet "database is locked", so
every call into the store is retried with backoff; a store that cannot be written (read-only,
corrupt) is one TrackingError line, without SQL. URLs in params and tags are redacted. A run
ended by SIGTERM or Ctrl-C is marked FAILED; one left RUNNING by a killed process (SIGKILL)
is marked FAILED by the next run of the same stage and domain on the same machine. Processes
that open a store file no one has made yet take turns (a lock file beside it): MLflow creates
and migrates the tables on first use, and two doing so at once collide ("duplicate column").
"""

from __future__ import annotations

import contextlib
import logging
import os
import random
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

from lvdiffusor.config import flatten, repo_root, stage_params
from lvdiffusor.errors import LvdError
from lvdiffusor.redact import redact_text

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
os.environ.setdefault("DO_NOT_TRACK", "true")

T = TypeVar("T")
_SECRET_HINTS = ("api_key", "secret", "token", "password")
# The driver's own message inside SQLAlchemy's text, e.g. "(sqlite3.OperationalError) attempt to
# write a readonly database", without the SQL and parameters that follow it.
_DB_MESSAGE = re.compile(r"\((?:\w+\.)*\w*Error\) ([^\n\[]+)")


class TrackingError(LvdError):
    """The MLflow store cannot be used (read-only, corrupt, locked for too long)."""


def tracking_uri(params: Mapping | None = None, root: Path | None = None) -> str:
    """Returns the absolute sqlite:/// URI of the store ($MLFLOW_TRACKING_URI wins)."""
    if os.environ.get("MLFLOW_TRACKING_URI"):
        return os.environ["MLFLOW_TRACKING_URI"]
    root = _main_root(root or repo_root())
    rel = ((params or {}).get("tracking") or {}).get("uri", "mlflow.db")
    path = Path(rel) if Path(rel).is_absolute() else root / rel
    return f"sqlite:///{path.resolve()}"


@contextlib.contextmanager
def _store_init_lock(uri: str) -> Iterator[None]:
    """While the block runs, no other process of ours opens the SQLite store of `uri` for the
    first time: an exclusive flock on `<db>.lock` beside it (nothing for other stores, and no
    wait where the lock file cannot be made: a read-only store fails on its own, in one line)."""
    if not uri.startswith("sqlite:///"):
        yield
        return
    import fcntl

    lock = Path(uri[len("sqlite:///"):] + ".lock")
    try:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError:
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock


def store_client(uri: str | None = None) -> Any:
    """Returns an MlflowClient of the store (default: tracking_uri()), its tables made, if this is
    the store's first use, while no other process of ours makes them: for readers of the store
    beside the stages (a report, a test)."""
    import mlflow

    uri = uri or tracking_uri()
    with _store_init_lock(uri):
        client = mlflow.MlflowClient(uri)
        _retry(lambda: client.search_experiments(max_results=1))
    return client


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


def _is_store_error(err: Exception) -> bool:
    """Returns whether `err` comes from MLflow's store or the database under it."""
    import sqlite3

    from mlflow.exceptions import MlflowException
    from sqlalchemy.exc import SQLAlchemyError

    return isinstance(err, (MlflowException, SQLAlchemyError, sqlite3.Error))


def _store_error(err: Exception) -> TrackingError:
    """Returns the one-line TrackingError of a store failure: the store and the driver's words."""
    import mlflow

    text = str(err)
    found = _DB_MESSAGE.search(text)
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    message = found.group(1).strip() if found else (lines[0][:300] if lines else type(err).__name__)
    store = mlflow.get_tracking_uri().removeprefix("sqlite:///")
    return TrackingError(f"the MLflow store {store} cannot be used: {message}")


class _StoreErrorsRaised(logging.Filter):
    """Drops MLflow's own report of a store error (its traceback and SQL): the error is raised
    again, and stage_run reports it as one TrackingError line."""

    def filter(self, record: logging.LogRecord) -> bool:
        return record.levelno < logging.ERROR


def _quiet_store_errors() -> None:
    store_log = logging.getLogger("mlflow.store.db.utils")
    if not any(isinstance(f, _StoreErrorsRaised) for f in store_log.filters):
        store_log.addFilter(_StoreErrorsRaised())


# The store errors that another try gets past: SQLite's lock, held by another process for a moment.
_LOCKED = ("locked",)
# And, for a dataset input: a queued sweep (`dvc queue start -j 2`) trains on the same dataset in
# two experiments at once; both insert MLflow's (experiment, name, digest) dataset row, and the
# later insert fails on that unique constraint. The row exists by then, so another try links the
# run to it.
_DATASET_RACE = (*_LOCKED, "unique constraint failed: datasets")


def _retry(fn: Callable[[], T], attempts: int = 8, transient: Sequence[str] = _LOCKED) -> T:
    """Returns fn(), tried again (with a growing, jittered pause) while it fails with an error whose
    text holds one of `transient` (lower case); a store error is then one TrackingError line."""
    for k in range(attempts):
        try:
            return fn()
        except Exception as err:  # mlflow wraps sqlite errors in its own classes
            text = str(err).lower()
            if any(marker in text for marker in transient) and k < attempts - 1:
                time.sleep(min(0.2 * 2**k, 5.0) * (1 + random.random()))
                continue
            if _is_store_error(err):
                raise _store_error(err) from None
            raise
    raise AssertionError("unreachable")


def file_md5(path: str | Path) -> str:
    """Returns the md5 of a file's bytes, as DVC 3 records it for a file in an output."""
    import hashlib

    with open(path, "rb") as f:
        return hashlib.file_digest(f, "md5").hexdigest()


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
        flat = {k: redact_text(str(v))[:500] for k, v in _public_params(params).items()}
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
        clean = {k: redact_text(str(v)) for k, v in tags.items()}
        _retry(lambda: self._mlflow.set_tags(clean))

    def log_dataset(self, path: str | Path, name: str, context: str = "training") -> None:
        """Logs the parquet table at `path` as the run's input `name` (the UI's Dataset column), with
        the file's md5 as its digest: the hash DVC records for the same file, so `dvc diff` and the
        run name the same version. Its source is the path as given (relative to the repository)."""
        import warnings

        import mlflow.data
        import pandas as pd

        frame = pd.read_parquet(path)
        # MLflow's hints on local paths and integer columns; the schema is inferred when the input
        # is logged, not when the dataset is made, so the filter covers both.
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="(The specified dataset source|Hint: Inferred schema)")
            dataset = mlflow.data.from_pandas(frame, source=str(path), name=name, digest=file_md5(path))
            _retry(lambda: self._mlflow.log_input(dataset, context=context), transient=_DATASET_RACE)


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

    def log_dataset(self, path: str | Path, name: str, context: str = "training") -> None:
        pass


def experiment_name(domain: str | None) -> str:
    return f"lvdiffusor-{domain}" if domain else "lvdiffusor"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def fail_stale_runs(client: Any, exp_id: str, stage: str) -> list[str]:
    """Returns the ids of the runs of `stage` left RUNNING by a dead process, now marked FAILED.

    Only runs started on this host are judged (by the pid in their `lvd.pid` tag): a run of
    another machine, or of a process still alive (a parallel worker), is left alone.
    """
    host = socket.gethostname()
    query = f"tags.stage = '{stage}' and attributes.status = 'RUNNING'"
    runs = _retry(lambda: client.search_runs([exp_id], filter_string=query, max_results=1000))
    stale = []
    for r in runs:
        pid = r.data.tags.get("lvd.pid", "")
        if r.data.tags.get("lvd.host") != host or not pid.isdigit() or int(pid) == os.getpid() or _alive(int(pid)):
            continue
        _retry(lambda: client.set_terminated(r.info.run_id, status="FAILED"))
        stale.append(r.info.run_id)
    return stale


def _fail_own_runs(client: Any, exp_id: str, stage: str) -> None:
    """Marks FAILED the runs of `stage` that this process left RUNNING (by its pid and host)."""
    query = (f"tags.stage = '{stage}' and attributes.status = 'RUNNING' and tags.`lvd.pid` = '{os.getpid()}' "
             f"and tags.`lvd.host` = '{socket.gethostname()}'")
    try:
        for r in client.search_runs([exp_id], filter_string=query, max_results=100):
            client.set_terminated(r.info.run_id, status="FAILED")
    except Exception:  # the store itself failed; the next run of the stage marks it (fail_stale_runs)
        pass


@contextlib.contextmanager
def signals_interrupt() -> Iterator[None]:
    """While the block runs, SIGTERM raises KeyboardInterrupt as Ctrl-C does, so that the
    block's cleanup (ending the MLflow run as FAILED, removing temp files, ending a pool's
    workers) runs before exit. stage_main sets it around every stage, tracked or not."""
    if threading.current_thread() is not threading.main_thread():
        yield  # signal handlers can only be set from the main thread
        return

    def interrupt(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(signal.Signals(signum).name)

    previous = signal.signal(signal.SIGTERM, interrupt)
    previous_hook = sys.unraisablehook
    sys.unraisablehook = _redeliver_swallowed(previous_hook)
    try:
        yield
    finally:
        sys.unraisablehook = previous_hook
        signal.signal(signal.SIGTERM, previous)


def _redeliver_swallowed(previous_hook: Any) -> Any:
    """Returns an unraisable hook that delivers again an interrupt which Python swallowed: a
    signal that lands while a finalizer or a weakref callback runs (the garbage collector, at any
    moment) raises its KeyboardInterrupt there, where it can only be printed and ignored, and the
    stage would go on waiting (a refine on an LLM that never answers: for llm.timeout). The
    signal is raised again a moment later, from a thread, so that the main thread takes it
    outside the finalizer."""

    def hook(unraisable: Any) -> None:
        err = unraisable.exc_value
        if isinstance(err, KeyboardInterrupt):
            which = signal.SIGTERM if err.args == ("SIGTERM",) else signal.SIGINT
            timer = threading.Timer(0.05, signal.raise_signal, args=(which,))
            timer.daemon = True
            timer.start()
            return
        previous_hook(unraisable)

    return hook


@contextlib.contextmanager
def _signals_ignored() -> Iterator[None]:
    """While the block runs (the run's last write), SIGTERM and SIGINT wait."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


@contextlib.contextmanager
def stage_run(stage: str, domain: str | None, params: Mapping, logged: Mapping | None = None,
              extra: Mapping | None = None) -> Iterator[Run]:
    """Opens one MLflow run for a stage execution and logs `logged` and `extra` as its params.

    `logged` defaults to the params that dvc.yaml declares for `stage` (config.declared_params),
    so the run's params and the stage's DVC dependencies are one declaration; all params where
    dvc.yaml has no such stage.

    Switched off with LVD_TRACKING=0, for library use outside the pipeline.
    """
    if os.environ.get("LVD_TRACKING", "1") == "0":
        with signals_interrupt():  # untracked, a SIGTERM is the same interruption
            yield _NullRun()
        return
    logged = {**(stage_params(params, stage, domain) if logged is None else logged), **(extra or {})}
    import mlflow

    _quiet_store_errors()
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

    with _store_init_lock(tracking_uri(params)):  # the first use of the store makes and migrates its tables
        exp_id = _retry(_experiment)
    dvc_exp = os.environ.get("DVC_EXP_NAME", "")
    hydra_job = os.environ.get("LVD_HYDRA_JOB", "")
    run_name = f"{stage}-{dvc_exp}" if dvc_exp else stage
    if hydra_job:
        run_name += f"-job{hydra_job.split(':', 1)[0]}"
    fail_stale_runs(mlflow.MlflowClient(), exp_id, stage)
    # The tags go with the run's creation, so that no run exists without the pid that judges it.
    tags = {
        "stage": stage,
        "domain": domain or "",
        "git_commit": git_commit(),
        "dvc_exp_name": dvc_exp,
        "hydra_job": redact_text(hydra_job),
        "lvd.host": socket.gethostname(),
        "lvd.pid": str(os.getpid()),
    }
    status = "FAILED"
    with signals_interrupt():
        try:
            _retry(lambda: mlflow.start_run(experiment_id=exp_id, run_name=run_name, tags=tags))
        except BaseException:
            # Interrupted inside start_run, after the store made the run but before it became the
            # active one: mark this process's run FAILED, or it would stay RUNNING while we exit.
            with _signals_ignored():
                _fail_own_runs(mlflow.MlflowClient(), exp_id, stage)
            raise
        try:
            run = Run(mlflow)
            run.log_params(logged)
            yield run
            status = "FINISHED"
        finally:
            with _signals_ignored():
                try:
                    _retry(lambda: mlflow.end_run(status=status))
                except TrackingError:
                    if status == "FINISHED":
                        raise
                    # the run failed already: its own error is the one to report
