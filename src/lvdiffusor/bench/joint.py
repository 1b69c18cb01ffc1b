"""`lvd bench joint`: one model for many functions against a model per domain, on the val splits (issue 32).

For each conditioning (FiLM or tokens, params.yaml joint.conditioning's choices), each way of reading
the hand (`--hands`: a token, a mirror of the frame, or both; lvdiffusor.diffusion.joint.HANDS) and
each number of training steps, one joint model is trained per seed on every domain's `full` train split at once
(lvdiffusor.diffusion.train.train_joint, params.yaml's model and train blocks with joint.function_dim),
and K goals per scene of each domain's val split are drawn under that domain's function with
params.yaml's sampler. Beside it, the dedicated model of each domain: models/D/full/seedS.pt where
`dvc repro` wrote it (`--train-dedicated` trains it here instead, with the same seed). Printed per
domain, as means over the seeds: position coverage (metres^2) and its ratio to the dedicated
model's, the paired Wilcoxon test of each scene's coverage against the dedicated model's (the
scenes where the joint model is closer, and p), functional accuracy, and collision.

`--held-out D` also trains, per conditioning and seed, a joint model without domain D and scores
it on D's val split: a function it never saw, composed of parts it did (D = office_lefthanded:
left-handed dinners and right-handed desks, never a left-handed desk).

Never the test split: the conditioning and the budget are chosen here (docs/diffusion.md).

    lvd bench joint --conditionings film,tokens --hands token,reflection,both --steps 2000,4000 --seeds 0
    lvd bench joint --conditionings film --held-out office_lefthanded
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lvdiffusor.config import load_params, to_dict
from lvdiffusor.errors import LvdError
from lvdiffusor.names import FULL


def score(model, scenes, domain, k: int, solver: str, sampler: dict, seed: int) -> dict:
    """Returns coverage (per scene and mean), functional accuracy and collision of K goals per scene."""
    from lvdiffusor.bench.orientation import goal_layouts
    from lvdiffusor.diffusion import draw_goals
    from lvdiffusor.evaluation.metrics import collision_rate, coverage_score, functional_accuracy
    from lvdiffusor.evaluation.model_free import configuration

    goals = draw_goals(model, [configuration(s) for s in scenes], k, solver, sampler, seed)
    layouts = [g for s, xy, t in zip(scenes, goals.positions, goals.yaws) for g in goal_layouts(s, xy, t)]
    per_scene = [coverage_score(s, xy) for s, xy in zip(scenes, goals.positions)]
    return {"scene_coverage": per_scene, "coverage": float(np.mean(per_scene)),
            "functional_accuracy": functional_accuracy(layouts, domain),
            "collision_rate": collision_rate(layouts, domain)}


def mean_rows(runs: Sequence[dict]) -> dict:
    """Returns the seeds' scores as one row: each scene's mean coverage, and the means of the rest."""
    return {"scene_coverage": np.mean([r["scene_coverage"] for r in runs], axis=0).tolist(),
            **{k: float(np.mean([r[k] for r in runs])) for k in ("coverage", "functional_accuracy", "collision_rate")}}


def main(argv: Sequence[str] | None = None) -> int:
    from lvdiffusor.diffusion import load_model, save_model
    from lvdiffusor.diffusion.config import load_model_config
    from lvdiffusor.diffusion.function_conditioning import CONDITIONINGS
    from lvdiffusor.diffusion.joint import HANDS, JointConfig
    from lvdiffusor.diffusion.pose import symmetries_of
    from lvdiffusor.diffusion.train import train_joint, train_model
    from lvdiffusor.domains import load_domain
    from lvdiffusor.evaluation.aggregate import paired_test
    from lvdiffusor.io import write_json
    from lvdiffusor.jobs.train import read_splits
    from lvdiffusor.paths import Paths

    parser = argparse.ArgumentParser(prog="lvd bench joint", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--domains", default=None, help="comma-separated (default: every domain of params.yaml)")
    parser.add_argument("--conditionings", default=",".join(CONDITIONINGS), help="comma-separated: film, tokens")
    parser.add_argument("--hands", default=None, help="how the hand is read, comma-separated, of token, reflection, "
                                                      "both (default: params.yaml joint.hand)")
    parser.add_argument("--steps", default=None, help="training steps of the joint models, comma-separated "
                                                      "(default: params.yaml joint.steps)")
    parser.add_argument("--seeds", default="0", help="training seeds, comma-separated (scores are their means)")
    parser.add_argument("--k", type=int, default=10, help="goals per val scene")
    parser.add_argument("--held-out", action="append", default=[], metavar="D",
                        help="also train joint models without domain D and score them on D's val split (repeatable)")
    parser.add_argument("--train-dedicated", action="store_true",
                        help="train each domain's dedicated model here (default: read models/D/full/seedS.pt)")
    parser.add_argument("--dedicated-cache", type=Path, default=None, metavar="DIR",
                        help="with --train-dedicated: read DIR/D_seedS.pt where it is there, else train and write it")
    parser.add_argument("--out", type=Path, default=None, help="also write the rows as JSON here")
    args = parser.parse_args(argv)
    params = load_params()
    joint_cfg = JointConfig.from_mapping(to_dict(params.joint))
    names = args.domains.split(",") if args.domains else list(params.domains)
    kinds = [c.strip() for c in args.conditionings.split(",") if c.strip()]
    bad = [c for c in kinds if c not in CONDITIONINGS]
    if bad:
        raise LvdError(f"--conditionings: {bad[0]!r} is not one of {', '.join(CONDITIONINGS)}")
    steps_list = [int(s) for s in args.steps.split(",")] if args.steps else [joint_cfg.steps]
    hands = [h.strip() for h in args.hands.split(",")] if args.hands else [joint_cfg.hand]
    bad = [h for h in hands if h not in HANDS]
    if bad:
        raise LvdError(f"--hands: {bad[0]!r} is not one of {', '.join(HANDS)}")
    seeds = [int(s) for s in args.seeds.split(",")]
    for d in args.held_out:
        if d not in names:
            raise LvdError(f"--held-out {d}: not one of the domains {names}")
    sampler = to_dict(params.sampler)
    solver = sampler.pop("name")
    model_cfg = load_model_config(params.model).model_dump()
    domains = {n: load_domain(params, n) for n in names}
    splits = {}
    for n in names:
        path = Paths(Path.cwd(), n).dataset(FULL)
        if not Path(path).is_file():
            raise LvdError(f"{path}: not found (make it with `dvc repro dataset@{n}`)")
        splits[n] = read_splits(path, domains[n])
    print(f"lvd bench joint: domains {names}, conditionings {kinds}, steps {steps_list}, seeds {seeds}, K={args.k}, "
          f"sampler {solver}; val scenes {', '.join(f'{n} {len(v)}' for n, (_, v) in splits.items())}", flush=True)
    rows = []
    dedicated: dict[str, dict] = {}
    for n in names:
        runs = []
        for seed in seeds:
            cached = args.dedicated_cache / f"{n}_seed{seed}.pt" if args.dedicated_cache is not None else None
            if args.train_dedicated and cached is not None and cached.is_file():
                model = load_model(cached)
            elif args.train_dedicated:
                d = domains[n]
                model = train_model(*splits[n], domain=n, categories=d.categories, workspace=d.ws,
                                    max_objects=d.max_objects, stacking=d.stacking, symmetries=symmetries_of(d),
                                    model_cfg=model_cfg, train_cfg=to_dict(params.train), seed=seed).model
                if cached is not None:
                    save_model(cached, model)
            else:
                model = load_model(Paths(Path.cwd(), n).model(FULL, seed))
            runs.append(score(model, splits[n][1], domains[n], args.k, solver, sampler, seed))
        dedicated[n] = mean_rows(runs)
        rows.append({"domain": n, "model": "dedicated", **dedicated[n]})
        print(f"  {n:18s} dedicated            coverage {dedicated[n]['coverage']:.4f}  functional "
              f"{dedicated[n]['functional_accuracy']:.3f}  collision {dedicated[n]['collision_rate']:.3f}", flush=True)

    def report(label: str, name: str, row: dict, seconds: float, trained_on: list[str]) -> None:
        test = paired_test(row["scene_coverage"], dedicated[name]["scene_coverage"])
        ratio = row["coverage"] / dedicated[name]["coverage"]
        rows.append({"domain": name, "model": label, "trained_on": trained_on, "train_seconds": seconds,
                     "vs_dedicated": test, "coverage_vs_dedicated": ratio, **row})
        print(f"  {name:18s} {label:20s} coverage {row['coverage']:.4f} ({ratio:.3f}x dedicated, closer in "
              f"{test['wins']}/{len(row['scene_coverage'])} scenes, Wilcoxon p {test['p']:.2g})  functional "
              f"{row['functional_accuracy']:.3f}  collision {row['collision_rate']:.3f}  train {seconds:.0f} s",
              flush=True)

    train_cfg = to_dict(params.train)
    for kind, hand in [(k, h) for k in kinds for h in hands]:
        for steps in steps_list:
            cfg = {**train_cfg, "steps": steps}
            for held in [None, *args.held_out]:
                seen = [n for n in names if n != held]
                runs: dict[str, list] = {n: [] for n in names}
                seconds = []
                for seed in seeds:
                    t0 = time.perf_counter()
                    model = train_joint({n: splits[n] for n in seen}, [domains[n] for n in seen], conditioning=kind,
                                        function_dim=joint_cfg.function_dim, hand=hand, model_cfg=model_cfg,
                                        train_cfg=cfg,
                                        seed=seed).model
                    seconds.append(time.perf_counter() - t0)
                    for n in names if held is None else [held]:
                        runs[n].append(score(model.for_domain(domains[n]), splits[n][1], domains[n], args.k, solver,
                                             sampler, seed))
                label = f"{kind} {hand} {steps}" + ("" if held is None else f" w/o {held}")
                for n, r in runs.items():
                    if r:
                        report(label, n, mean_rows(r), float(np.median(seconds)), seen)
    if args.out is not None:
        write_json(args.out, {"rows": rows, "k": args.k, "solver": solver, "seeds": seeds})
    return 0
