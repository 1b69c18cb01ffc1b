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
        _run_hydra(name, root, overrides, lambda cfg: _guarded(name, run_with, cfg))
    else:
        _guarded(name, lambda _: run_with(load_params(args.params)), None)


def _guarded(name: str, fn: Callable, arg) -> None:
    """Runs fn(arg); a user-caused error ends the process with one line and exit code 2,
    an interruption (Ctrl-C, SIGTERM during a tracked run) with one line and exit code 130."""
    try:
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
    """Runs `run_with` under Hydra's own entry point (single run or -m multirun)."""
    import os

    import hydra
    from hydra.core.hydra_config import HydraConfig

    @hydra.main(config_path=str(root / "conf"), config_name="config", version_base=None)
    def _job(cfg: DictConfig) -> None:
        from omegaconf import OmegaConf

        job = HydraConfig.get().job
        num = OmegaConf.select(job, "num", default=0, throw_on_missing=False)
        os.environ["LVD_HYDRA_JOB"] = f"{num if num is not None else 0}:{job.override_dirname or 'default'}"
        run_with(cfg)

    sys.argv = [f"stages/{name}.py", *overrides]
    _job()
