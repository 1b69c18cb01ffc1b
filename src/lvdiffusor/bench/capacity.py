"""`lvd bench capacity`: network, training and sampler settings compared on the same footing.

Each setting (overrides of params.yaml's `model`, `train` and `sampler` blocks) trains the `full`
model of a domain on the same dataset file, with the same seeds, and is scored on that file's val
split (`--score-on FILE`: on a hand-made val set such as benchmarks/val/D.json instead, or beside
it) with the sampler of params.yaml (guidance included) and the setting's sampler overrides:
coverage score, single-goal distance, functional accuracy and collision rate of K goals per val
scene, beside its training time and scenes/s measured in this run. Settings with the same model and
train overrides share their trained models; with `--models DIR` the models are read from
DIR/seedS.pt (what stage train wrote from that dataset) and settings may change only the sampler.
`--repeats R` samples each model R times (sampling seeds seed, seed + 1000, ...): the scores are
means over models and repeats, and the spread of the coverage over those runs is printed, so a
difference between settings can be set against the noise of the sampling. Lookup's scores on the
same scenes are printed as a reference, and with `--dallebot` DALL-E-Bot-style's (one run per seed).
Never the test split: settings are chosen here, and the test split only reports the choice.

    lvd bench capacity --domain office_vanilla --dataset data/office_vanilla/dataset/full.parquet \\
        --settings "base; model.hidden=96; model.layers=3; model.attention_heads=4; train.lr_schedule=cosine"
    lvd bench capacity --domain office_vanilla --dataset data/office_vanilla/dataset/full.parquet \\
        --models models/office_vanilla/full --seeds 0,1,2 --repeats 4 --settings "base; sampler.prior=iid"
    lvd bench capacity ... --settings "base; sampler.repulsion.weight=0.1,sampler.repulsion.sigma_full=1.0"
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from lvdiffusor.config import load_params, to_dict
from lvdiffusor.diffusion.sampler_config import NESTED_BLOCKS, merge_sampler
from lvdiffusor.errors import LvdError

BLOCKS = ("model", "train", "sampler")


def parse_settings(text: str) -> list[tuple[str, dict, dict, dict]]:
    """Returns [(label, model overrides, train overrides, sampler overrides)] of
    "a.b=v,c.d=w; ..." ("base": none); sampler.guidance.KEY and sampler.repulsion.KEY give a
    nested override (merged into that block by merge_sampler)."""
    import yaml

    out = []
    for part in (p.strip() for p in text.split(";")):
        if not part:
            continue
        over: dict[str, dict] = {b: {} for b in BLOCKS}
        if part != "base":
            for item in part.split(","):
                key, sep, value = item.strip().partition("=")
                block, _, name = key.partition(".")
                sub, _, leaf = name.partition(".")
                nested = block == "sampler" and sub in NESTED_BLOCKS and leaf and "." not in leaf
                if (not sep or block not in BLOCKS or not name or name == "name"
                        or (not nested and ("." in name or name in NESTED_BLOCKS))):
                    raise LvdError(f"--settings: {item!r}: expected model.KEY=VALUE, train.KEY=VALUE, sampler.KEY=VALUE "
                                   "(the solver's own options, not its name) or sampler.guidance.KEY / "
                                   "sampler.repulsion.KEY=VALUE")
                if nested:
                    over[block].setdefault(sub, {})[leaf] = yaml.safe_load(value)
                else:
                    over[block][name] = yaml.safe_load(value)
        out.append((part, over["model"], over["train"], over["sampler"]))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    from lvdiffusor.diffusion import draw_goals, load_model, train_model
    from lvdiffusor.diffusion.pose import symmetries_of
    from lvdiffusor.domains import load_domain
    from lvdiffusor.evaluation import run_methods
    from lvdiffusor.evaluation.lookup import Lookup
    from lvdiffusor.evaluation.methods import DiffusionMethod, LookupMethod
    from lvdiffusor.jobs.train import read_splits

    parser = argparse.ArgumentParser(prog="lvd bench capacity", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--domain", required=True)
    parser.add_argument("--dataset", required=True, help="a dataset variant file (its train and val splits are used)")
    parser.add_argument("--settings", default="base",
                        help='"base; model.hidden=96; train.steps=3000,train.lr=1e-3; sampler.temperature=0.8"')
    parser.add_argument("--seeds", default="0", help="training seeds, comma-separated (scores are averaged)")
    parser.add_argument("--models", type=Path, default=None,
                        help="read the models from DIR/seedS.pt instead of training them (sampler settings only)")
    parser.add_argument("--k", type=int, default=10, help="goals per val scene")
    parser.add_argument("--dallebot", action="store_true",
                        help="also score DALL-E-Bot-style (params.yaml's VLM and detector) on the val scenes, per seed")
    parser.add_argument("--score-on", action="append", default=None, metavar="val|FILE",
                        help="the scenes to score on: the dataset's val split (`val`, the default) or a hand-made "
                             "val set (benchmarks/val/D.json); repeatable, one row per setting and scene set. "
                             "Training keeps the best weights on the dataset's val split either way")
    parser.add_argument("--repeats", type=int, default=1,
                        help="sampling runs per model (seeds seed + 1000 r); the coverage's spread over runs is printed")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        raise LvdError(f"--repeats: expected at least 1, got {args.repeats}")
    params = load_params()
    domain = load_domain(params, args.domain)
    settings = parse_settings(args.settings)
    if args.models is not None and any(m or t for _, m, t, _ in settings):
        raise LvdError("--models: the models are read, not trained, so a setting may change only sampler.KEY")
    train, val = read_splits(args.dataset, domain)
    if not val:
        raise LvdError(f"{args.dataset}: no val split to score on")
    score_sets: dict[str, list] = {}
    for name in args.score_on or ["val"]:
        if name == "val":
            score_sets["val split"] = val
        else:
            from lvdiffusor.evaluation.benchmark import load_val

            score_sets[name] = load_val(name, domain)
    seeds = [int(s) for s in args.seeds.split(",")]
    sampler = to_dict(params.sampler)
    solver = sampler.pop("name")
    print(f"lvd bench capacity: {domain.name}, {len(train)} train / {len(val)} val scenes of {args.dataset}, "
          f"seeds {seeds}, K={args.k}, sampler {solver} (guided: {'guidance' in sampler}, "
          f"repulsion weight {(sampler.get('repulsion') or {}).get('weight', 0)}), "
          f"models {args.models or 'trained here'}, torch {torch.__version__}")
    for where, scenes in score_sets.items():
        tag = f" [{where}, {len(scenes)} scenes]" if len(score_sets) > 1 or where != "val split" else ""
        lookup = run_methods(scenes, [LookupMethod(Lookup(domain, train))], domain, args.k, seeds[0],
                             desc="lookup").scores["lookup"]
        print(f"  {'Lookup (reference)' + tag:44s} coverage {np.mean(lookup.coverage):.4f}  "
              f"goal distance {np.mean(lookup.goal_distance):.4f}  "
              f"functional {lookup.rates['functional_accuracy']:.3f}  collision {lookup.rates['collision_rate']:.3f}")
        if args.dallebot:
            from lvdiffusor.jobs.baselines import build_baselines

            bot = next(m for m in build_baselines(to_dict(params), domain) if m.key == "dallebot")
            runs = [run_methods(scenes, [bot], domain, args.k, seed, desc="dallebot").scores[bot.key] for seed in seeds]
            cov = [np.mean(s.coverage) for s in runs]
            spread = f" (sd {np.std(cov):.4f} over {len(cov)} runs)" if len(cov) > 1 else ""
            print(f"  {'DALL-E-Bot-style (reference)' + tag:44s} coverage {np.mean(cov):.4f}{spread}  "
                  f"goal distance {np.mean([np.mean(s.goal_distance) for s in runs]):.4f}  "
                  f"functional {np.mean([s.rates['functional_accuracy'] for s in runs]):.3f}  "
                  f"collision {np.mean([s.rates['collision_rate'] for s in runs]):.3f}", flush=True)
    trained: dict[str, tuple] = {}  # (model, train overrides, seed) -> (model, seconds, scenes/s, steps, parameters)

    def model_of(model_over: dict, train_over: dict, seed: int) -> tuple:
        key = json.dumps([model_over, train_over, seed], sort_keys=True)
        if key not in trained:
            if args.models is not None:
                path = args.models / f"seed{seed}.pt"
                if not path.is_file():
                    raise LvdError(f"--models: {path} not found (train it with `dvc repro train@{domain.name}`)")
                model = load_model(path)
                trained[key] = (model, 0.0, 0.0, 0, sum(p.numel() for p in model.score_net.parameters()))
            else:
                t0 = time.perf_counter()
                res = train_model(train, val, domain=domain.name, categories=domain.categories, workspace=domain.ws,
                                  max_objects=domain.max_objects, stacking=domain.stacking, symmetries=symmetries_of(domain),
                                  model_cfg={**to_dict(params.model), **model_over},
                                  train_cfg={**to_dict(params.train), **train_over}, seed=seed)
                trained[key] = (res.model, time.perf_counter() - t0, res.timing["scenes_per_s"] or 0.0,
                                res.metrics["steps"], res.metrics["parameters"])
        return trained[key]

    for label, model_over, train_over, sampler_over in settings:
        for where, scenes in score_sets.items():
            tag = f" [{where}]" if len(score_sets) > 1 or where != "val split" else ""
            rows = []
            for seed in seeds:
                model, sec, rate, steps, parameters = model_of(model_over, train_over, seed)
                method = DiffusionMethod("ours", model, solver, merge_sampler(sampler, sampler_over), draw_goals)
                for r in range(args.repeats):
                    s = run_methods(scenes, [method], domain, args.k, seed + 1000 * r, desc=label).scores["ours"]
                    rows.append((np.mean(s.coverage), np.mean(s.goal_distance), s.rates["functional_accuracy"],
                                 s.rates["collision_rate"], sec, rate, steps, parameters))
            table = np.array(rows, dtype=float)
            r = np.mean(table, axis=0)
            cost = (f"models of {args.models}" if args.models is not None
                    else f"{r[6]:.0f} steps in {r[4]:.0f} s ({r[5]:.0f} scenes/s)")
            spread = f" (sd {np.std(table[:, 0]):.4f} over {len(table)} runs)" if len(table) > 1 else ""
            print(f"  {label + tag:44s} coverage {r[0]:.4f}{spread}  goal distance {r[1]:.4f}  functional {r[2]:.3f}  "
                  f"collision {r[3]:.3f}  {cost}, {int(r[7])} parameters", flush=True)
    return 0
