"""Stage `train`: the score-diffusion models of a domain, one per dataset variant and training seed
(paper, Sec. IV-B).

Reads data/D/dataset/V.parquet (split train; val for the validation loss) of every variant;
writes models/D/V/seedS.pt (the self-describing model file, a pure function of data, params and
seed), reports/domains/D/train/V_seedS.json (metrics, with the wall-clock figures) and
reports/domains/D/loss/V_seedS.csv (the loss curve, a DVC plot) for every variant V and each of its
seeds: every seed of params `seeds` for `full`, the first `ablation_seed_count` for the ablations
(lvdiffusor.config.variant_seeds). The models train in train.workers processes (0: one per core;
the same files with any number); each is logged to MLflow as its own run (params, the loss of
every round, the files) when it finishes. `--variant` and `--seed` restrict the work; `lvd train`
does one model by hand.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from typing import Any

from lvdiffusor.config import variant_seeds
from lvdiffusor.datasets import VARIANTS
from lvdiffusor.diffusion.train import TrainConfig
from lvdiffusor.diffusion.variant import SeedResult, SeedTask, log_result, logged_params, summary_line, train_seed
from lvdiffusor.domains import Domain
from lvdiffusor.pipeline import Paths, StageContext, stage_main
from lvdiffusor.tracking import stage_run
from lvdiffusor.workers import map_tasks


def tasks_of(params: Mapping[str, Any], domain: Domain, paths: Paths, variants: list[str],
             seeds: list[int] | None = None) -> list[SeedTask]:
    """Returns one task per (variant, seed), in that order: the seeds `seeds` for every variant, or
    by default each variant's own (variant_seeds)."""
    return [SeedTask(params, domain, v, int(s), paths.dataset(v), paths.model(v, s),
                     paths.train_metrics(v, s), paths.loss_curve(v, s))
            for v in variants for s in (seeds if seeds is not None else variant_seeds(params, v))]


def train(params: Mapping[str, Any], domain: Domain, paths: Paths, variants: list[str],
          seeds: list[int] | None = None) -> list[str]:
    """Returns one summary line per model after training and logging every (variant, seed) model of tasks_of()."""
    tasks = tasks_of(params, domain, paths, variants, seeds)
    workers = TrainConfig.from_mapping(params["train"]).workers

    def log(i: int, result: SeedResult) -> None:
        t = tasks[i]
        with stage_run(f"train_{t.variant}", domain.name, params, logged=logged_params(params, domain.name, t.variant, t.seed)) as run:
            log_result(run, t, result)
        print(summary_line(domain.name, t.variant, result) + f" (seed {t.seed})", flush=True)

    results = map_tasks(train_seed, tasks, workers, desc=f"train {domain.name}", on_result=log)
    return [summary_line(domain.name, t.variant, r) + f" (seed {t.seed})" for t, r in zip(tasks, results)]


def main() -> None:
    def add_arguments(p: argparse.ArgumentParser) -> None:
        p.add_argument("--variant", choices=VARIANTS, action="append",
                       help="train only this variant (repeatable; default: every variant)")
        p.add_argument("--seed", type=int, action="append",
                       help="train this training seed for every variant (repeatable; default: params `seeds` "
                            "for full, the first ablation_seed_count of them for the ablations)")

    def body(ctx: StageContext) -> None:
        assert ctx.domain is not None and ctx.paths is not None
        variants = ctx.args.variant or list(VARIANTS)
        lines = train(ctx.params, ctx.domain, ctx.paths, variants, ctx.args.seed)
        print(f"train {ctx.domain.name}: {len(lines)} model{'s' if len(lines) != 1 else ''}")

    stage_main("train", body, add_arguments=add_arguments)


if __name__ == "__main__":
    main()
