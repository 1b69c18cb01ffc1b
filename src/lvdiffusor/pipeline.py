"""What every stage entry point shares: its command line, params and one-line errors.

A stage script is `def <stage>(...)` doing the work through the library, and a `main()` that
calls `stage_main`. Paths are fixed by dvc.yaml and derived here, in one place.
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
from lvdiffusor.redact import install_log_redaction
from lvdiffusor.workers import freeze_at_exit


@dataclass(frozen=True)
class Paths:
    """The files of one domain, as dvc.yaml names them."""

    root: Path
    domain: str

    @property
    def data(self) -> Path:
        return self.root / "data" / self.domain

    @property
    def prompts(self) -> Path:
        return self.data / "prompts.parquet"

    @property
    def images(self) -> Path:
        return self.data / "images"

    @property
    def vlm_truth(self) -> Path:
        return self.data / "vlm_truth.parquet"

    @property
    def detections(self) -> Path:
        return self.data / "detections.parquet"

    @property
    def refined(self) -> Path:
        return self.data / "refined.parquet"

    @property
    def rejections(self) -> Path:
        return self.data / "rejections.parquet"

    @property
    def transcripts(self) -> Path:
        return self.data / "transcripts.jsonl"

    @property
    def text_only(self) -> Path:
        return self.data / "text_only.parquet"

    @property
    def text_only_transcripts(self) -> Path:
        return self.data / "transcripts_text_only.jsonl"

    @property
    def llm_cache(self) -> Path:
        return self.root / "llm_cache" / self.domain

    @property
    def dataset_dir(self) -> Path:
        return self.data / "dataset"

    def dataset(self, variant: str) -> Path:
        return self.dataset_dir / f"{variant}.parquet"

    def model(self, variant: str = "full", seed: int = 0) -> Path:
        """Returns the model file of a dataset variant trained with training seed `seed`."""
        return self.root / "models" / self.domain / variant / f"seed{seed}.pt"

    def train_metrics(self, variant: str, seed: int) -> Path:
        return self.reports / "train" / f"{variant}_seed{seed}.json"

    def loss_curve(self, variant: str, seed: int) -> Path:
        return self.reports / "loss" / f"{variant}_seed{seed}.csv"

    def eval_scores(self, seed: int) -> Path:
        """Returns the per-scene scores of every method with one seed (stage evaluate)."""
        return self.reports / "eval" / f"seed{seed}.json"

    def eval_goals(self, seed: int) -> Path:
        """Returns the goal layouts of every method with one seed (stage evaluate)."""
        return self.data / "eval" / f"goals_seed{seed}.parquet"

    @property
    def benchmark(self) -> Path:
        """Returns the domain's hand-made benchmark layouts (benchmarks/D.json, in git)."""
        return self.root / "benchmarks" / f"{self.domain}.json"

    @property
    def reports(self) -> Path:
        return self.root / "reports" / "domains" / self.domain

    @property
    def reports_root(self) -> Path:
        """The folder of the cross-domain report (reports/README.md, reports/coverage.png)."""
        return self.root / "reports"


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
