"""What every stage entry point shares: its command line, params and one-line errors.

A job is `def <stage>(...)` doing the work through the libraries, and a `main()` that calls
`stage_main` (stages/<stage>.py calls it). The files are lvdiffusor.paths.Paths'.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from omegaconf import DictConfig

from lvdiffusor.config import load_params, repo_root
from lvdiffusor.domains import Domain, load_domain
from lvdiffusor.errors import LvdError, os_error_line
from lvdiffusor.jobs.tracking import signals_interrupt
from lvdiffusor.paths import Paths
from lvdiffusor.redact import install_log_redaction
from lvdiffusor.workers import freeze_at_exit


@dataclass(frozen=True)
class StageContext:
    params: DictConfig
    domain: Domain | None
    paths: Paths | None
    args: argparse.Namespace


def stage_main(
    name: str,
    body: Callable[[StageContext], None],
    per_domain: bool = True,
    add_arguments: Callable[[argparse.ArgumentParser], None] | None = None,
) -> None:
    """Parses `--domain` (and extra arguments), loads params.yaml and runs `body`.

    Anything else on the command line is handed to Hydra, which composes conf/ with those
    overrides instead of reading params.yaml: `python stages/train.py --domain D -m train.lr=1e-4,2e-4`
    runs one job per value (Hydra multirun), each its own MLflow run. An LvdError ends the stage
    with one line on stderr and exit code 2. URLs in log lines (Hydra's, httpx's) are redacted.
    """
    install_log_redaction()
    freeze_at_exit()
    parser = argparse.ArgumentParser(
        prog=f"stages/{name}.py", epilog="Other arguments are Hydra overrides (e.g. -m train.lr=1e-4,2e-4)."
    )
    if per_domain:
        parser.add_argument("--domain", required=True)
    parser.add_argument("--params", default=None, help="params file (default: params.yaml)")
    if add_arguments:
        add_arguments(parser)
    args, overrides = parser.parse_known_args()
    root = repo_root()

    def run_with(params: DictConfig) -> None:
        domain = load_domain(params, args.domain) if per_domain else None
        paths = Paths(root, args.domain) if per_domain else None
        body(StageContext(params, domain, paths, args))

    if overrides:
        _run_hydra(name, root, overrides, lambda cfg: guarded(name, run_with, cfg))
    else:
        guarded(name, lambda _: run_with(load_params(args.params)), None)


def guarded(name: str, fn: Callable, arg) -> None:
    """Runs fn(arg); a user-caused error ends the process with one line and exit code 2,
    an interruption (Ctrl-C, SIGTERM, tracked or not: LVD_TRACKING=0 too) with one line and
    exit code 130, after the cleanup of what it was doing (temp files, a pool's workers)."""
    try:
        with signals_interrupt():
            fn(arg)
    except LvdError as err:
        print(f"{name}: error: {err}", file=sys.stderr)
        sys.exit(2)
    except OSError as err:  # a full disk, a permission: the outputs already written stay intact
        print(f"{name}: error: {os_error_line(err)}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        sys.exit(130)


def _run_hydra(name: str, root: Path, overrides: list[str], run_with: Callable[[DictConfig], None]) -> None:
    """Runs `run_with` under Hydra's own entry point (single run or -m multirun).

    An override Hydra cannot apply (a key the composed config lacks, a config group option that
    does not exist, bad grammar) is a user error like any other: one line and exit code 2,
    `prompts: error: Could not override 'nosuch.key'. To append to your config use +nosuch.key=1
    (Key 'nosuch' is not in struct)`, not Hydra's lines and exit code 1. What the job itself
    raises goes on as it is; HYDRA_FULL_ERROR=1 in the environment shows Hydra's errors whole.
    """
    import os

    import hydra
    from hydra.core.hydra_config import HydraConfig
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    user_full_error = os.environ.get("HYDRA_FULL_ERROR")

    @hydra.main(config_path=str(root / "conf"), config_name="config", version_base=None)
    def _job(cfg: DictConfig) -> None:
        from omegaconf import OmegaConf

        job = HydraConfig.get().job
        num = OmegaConf.select(job, "num", default=0, throw_on_missing=False)
        os.environ["LVD_HYDRA_JOB"] = f"{num if num is not None else 0}:{job.override_dirname or 'default'}"
        _set_env("HYDRA_FULL_ERROR", user_full_error)  # the job runs in the user's environment
        try:
            run_with(cfg)
        except BaseException as err:
            try:
                err._lvd_job_error = True  # type: ignore[attr-defined]  # kept by pickling (a launcher's workers)
            except AttributeError:
                pass
            raise
        finally:
            os.environ["HYDRA_FULL_ERROR"] = "1"

    sys.argv = [f"stages/{name}.py", *overrides]
    os.environ["HYDRA_FULL_ERROR"] = "1"  # Hydra raises its errors, instead of printing them and exiting 1
    try:
        _job()
    except (HydraException, OmegaConfBaseException) as err:
        if getattr(err, "_lvd_job_error", False) or user_full_error == "1":
            raise
        from lvdiffusor.redact import redact_text

        print(f"{name}: error: {redact_text(_hydra_error_line(err))}", file=sys.stderr)
        sys.exit(2)
    finally:
        _set_env("HYDRA_FULL_ERROR", user_full_error)


def _set_env(name: str, value: str | None) -> None:
    import os

    if value is None:
        os.environ.pop(name, None)
    else:
        os.environ[name] = value


def _hydra_error_line(err: BaseException) -> str:
    """Returns Hydra's error about the overrides in one line: its lines joined (a list of options
    by commas), without the config search path, with the OmegaConf error under it in parentheses."""
    text = str(err).split("Config search path:")[0]
    out, listing = "", False
    for raw in text.splitlines():
        line = raw.strip()
        if not line:
            continue
        if out and raw[:1].isspace() and (listing or out.endswith(":")):  # an item of a list of options
            out += (" " if out.endswith(":") else ", ") + line
            listing = True
        else:
            out += ("" if not out else " " if out.endswith((".", ":", ";")) else "; ") + line
            listing = False
    override = getattr(err, "override", None)  # OverrideParseException: which override did not parse
    if override and override not in out:
        out = f"override {override!r}: {out}"
    cause = err.__cause__
    if isinstance(cause, Exception) and str(cause).strip():
        out += f" ({str(cause).strip().splitlines()[0]})"
    return out or type(err).__name__
