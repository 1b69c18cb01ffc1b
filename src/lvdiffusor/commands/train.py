"""`lvd train --domain D --variant V [--seed S] [--resume]`: the work of stage `train`, by hand.

Trains models/D/V/seedS.pt from data/D/dataset/V.parquet with params.yaml's `model` and `train`
blocks, writes reports/domains/D/train/V_seedS.json and reports/domains/D/loss/V_seedS.csv, and logs to
MLflow. `--resume` continues from the training state in the model file (written every
train.checkpoint_every_s seconds and at the end), e.g. after raising train.steps. A checkpoint
written before the end says so ({"unfinished": {"step", "steps"}}), and until a resume finishes
it `lvd sample` and `lvd execute` refuse it (naming this command) unless --allow-unfinished, and
the stages refuse it outright; the resumed file is the bytes of a training never stopped.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lvdiffusor.names import FULL

NAME = "train"
HELP = "train the diffusion model of a domain and dataset variant (the work of stage train)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from lvdiffusor.dataset_variants import VARIANTS

    p.add_argument("--domain", required=True)
    p.add_argument("--variant", default=FULL, choices=VARIANTS)
    p.add_argument("--seed", type=int, default=None, help="training seed (default: the first of params `seeds`)")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint in models/D/V/seedS.pt")
    p.add_argument("--params", type=Path, default=None, help="params file (default: params.yaml)")


def run(args: argparse.Namespace) -> int:
    from lvdiffusor.config import load_params, repo_root
    from lvdiffusor.domains import load_domain
    from lvdiffusor.jobs.tracking import stage_run
    from lvdiffusor.jobs.train import logged_params, summary_line, train_variant
    from lvdiffusor.paths import Paths

    params = load_params(args.params)
    domain = load_domain(params, args.domain)
    paths = Paths(repo_root(), args.domain)
    v = args.variant
    seed = args.seed if args.seed is not None else int(params["seeds"][0])
    with stage_run(f"train_{v}", domain.name, params, logged=logged_params(params, domain.name, v, seed)) as mlrun:
        result = train_variant(params, domain, paths.dataset(v), paths.model(v, seed),
                               paths.train_metrics(v, seed), paths.loss_curve(v, seed),
                               v, seed, resume=args.resume, run=mlrun)
    print(summary_line(domain.name, v, result))
    return 0
