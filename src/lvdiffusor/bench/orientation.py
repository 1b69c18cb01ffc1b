"""`lvd bench orientation`: how the model's state holds the yaw, compared on a val split (issue 31).

Each orientation (params.yaml model.orientation: none, embedded, wrapped) trains the `full` model
of each domain on the same dataset file with the same seeds and params.yaml's train block, and K
goals per scene of that file's val split (`--score-on FILE`: a hand-made val set, such as
benchmarks/val/D.json, instead or beside it) are drawn with params.yaml's sampler, guidance
included (`--score-on handmade`: each domain's hand-made val set, benchmarks/val/D.json). Printed
per domain, orientation and scene set, as means over the seeds:

- position coverage (the paper's score, metres^2) and its ratio to orientation none's, with the
  paired Wilcoxon test of each scene's coverage (its mean over the seeds) against none's on the
  same scenes (`paired_vs_none` in --out; the scenes where the orientation is closer, and p);
- SE(2) coverage (lvdiffusor.evaluation.orientation, lambda stated there);
- of the goal closest to each val layout in SE(2), the median yaw error over the objects whose
  symmetry is not full and the share within 10 degrees, with the worst category's median;
- the collision and out-of-workspace rates of the goals as oriented boxes.

A position-only model (none) has no yaw of its own: its goals keep the configuration's yaw (0,
lvdiffusor.evaluation.model_free.configuration), so its yaw columns are left out. Never the test
split: the representation is chosen here.

    lvd bench orientation --domains office_vanilla,dinner_lefthanded --seeds 0
    lvd bench orientation --orientations embedded,wrapped --score-on val --score-on handmade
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


def goal_layouts(scene, positions: np.ndarray, yaws: np.ndarray):
    """Returns the K goal layouts of `scene` as scenes: each object moved and turned to its goal."""
    from lvdiffusor.scene import Scene

    return [Scene(f"{scene.id}#g{k}", [o.moved(float(p[0]), float(p[1])).turned(float(t))
                                        for o, p, t in zip(scene.objects, xy, yaw)], dict(scene.meta))
            for k, (xy, yaw) in enumerate(zip(positions, yaws))]


def score_orientation(scenes, positions: Sequence[np.ndarray], yaws: Sequence[np.ndarray], domain,
                      with_yaw: bool) -> dict[str, float | None]:
    """Returns the scores of K goals (positions, yaws) per scene against `scenes` (module doc)."""
    from lvdiffusor.evaluation.metrics import collision_rate, coverage_score, out_of_workspace_rate
    from lvdiffusor.evaluation.orientation import (
        closest_goal_yaw_errors,
        merge_errors,
        orientation_summary,
        se2_coverage_score,
    )

    layouts = [g for s, xy, t in zip(scenes, positions, yaws) for g in goal_layouts(s, xy, t)]
    per_scene = [coverage_score(s, xy) for s, xy in zip(scenes, positions)]
    out: dict = {
        "coverage": float(np.mean(per_scene)),
        "scene_coverage": per_scene,
        "se2_coverage": None, "median_yaw_deg": None, "within_10deg": None, "worst_median_deg": None,
        "worst_category": None,
        "collision_rate": collision_rate(layouts, domain),
        "out_of_workspace_rate": out_of_workspace_rate(layouts, domain),
    }
    if with_yaw:
        out["se2_coverage"] = float(np.mean([se2_coverage_score(s, xy, t, domain)
                                             for s, xy, t in zip(scenes, positions, yaws)]))
        errors = merge_errors([closest_goal_yaw_errors(s, xy, t, domain) for s, xy, t in zip(scenes, positions, yaws)])
        every = np.degrees(np.concatenate([np.asarray(v, dtype=np.float64) for v in errors.values()])) if errors else None
        if every is not None and every.size:
            out["median_yaw_deg"] = float(np.median(every))
            out["within_10deg"] = float(np.mean(every <= 10.0))
            summary = orientation_summary(errors)
            worst = max(summary, key=lambda c: summary[c]["median_deg"])
            out["worst_median_deg"] = float(summary[worst]["median_deg"])
            out["worst_category"] = worst
    return out


def against_none(scene_coverage: Sequence[float], none: Sequence[float]) -> dict:
    """Returns the paired Wilcoxon test (lvdiffusor.evaluation.aggregate.paired_test) of an
    orientation's per-scene coverage (each scene's mean over the seeds) against none's on the same
    scenes: wins are the scenes where the orientation is closer."""
    from lvdiffusor.evaluation.aggregate import paired_test

    return paired_test(scene_coverage, none)


def _fmt(v, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def main(argv: Sequence[str] | None = None) -> int:
    from lvdiffusor.diffusion import draw_goals, save_model, train_model
    from lvdiffusor.diffusion.pose import symmetries_of
    from lvdiffusor.diffusion.pose import ORIENTATIONS
    from lvdiffusor.domains import load_domain
    from lvdiffusor.evaluation.benchmark import load_val
    from lvdiffusor.evaluation.model_free import configuration
    from lvdiffusor.evaluation.orientation import LAMBDA
    from lvdiffusor.io import write_json
    from lvdiffusor.jobs.train import read_splits
    from lvdiffusor.paths import Paths

    parser = argparse.ArgumentParser(prog="lvd bench orientation", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--domains", default=None, help="comma-separated (default: every domain of params.yaml)")
    parser.add_argument("--orientations", default=",".join(ORIENTATIONS), help="comma-separated, of none, embedded, wrapped")
    parser.add_argument("--seeds", default="0", help="training seeds, comma-separated (scores are their means)")
    parser.add_argument("--k", type=int, default=10, help="goals per val scene")
    parser.add_argument("--score-on", action="append", default=None, metavar="val|handmade|FILE",
                        help="the dataset's val split (`val`, the default), each domain's hand-made val set "
                             "(`handmade`, benchmarks/val/D.json) or a val set file; repeatable")
    parser.add_argument("--out", type=Path, default=None, help="also write the rows as JSON here")
    parser.add_argument("--save-models", type=Path, default=None, metavar="DIR",
                        help="also write each trained model to DIR/D_ORIENTATION_seedS.pt (for `lvd bench diffusion --model`)")
    args = parser.parse_args(argv)
    params = load_params()
    names = args.domains.split(",") if args.domains else list(params.domains)
    orientations = [o.strip() for o in args.orientations.split(",") if o.strip()]
    unknown = [o for o in orientations if o not in ORIENTATIONS]
    if unknown:
        raise LvdError(f"--orientations: {unknown[0]!r} is not one of {', '.join(ORIENTATIONS)}")
    seeds = [int(s) for s in args.seeds.split(",")]
    sampler = to_dict(params.sampler)
    solver = sampler.pop("name")
    rows = []
    if args.save_models is not None:
        args.save_models.mkdir(parents=True, exist_ok=True)
    print(f"lvd bench orientation: orientations {orientations}, seeds {seeds}, K={args.k}, sampler {solver} "
          f"(guided: {'guidance' in sampler}), train steps {params.train.steps}")
    for name in names:
        domain = load_domain(params, name)
        path = Paths(Path.cwd(), name).dataset(FULL)
        if not Path(path).is_file():
            raise LvdError(f"{path}: not found (make it with `dvc repro dataset@{name}`)")
        train, val = read_splits(path, domain)
        sets = {}
        for where in args.score_on or ["val"]:
            if where == "val":
                sets["val split"] = val
            elif where == "handmade":
                sets["hand-made val"] = load_val(Paths(Path.cwd(), name).val_set, domain)
            else:
                sets[where] = load_val(where, domain)
        if args.score_on is None and not val:
            raise LvdError(f"{path}: no val split to score on")
        print(f"{name}: {len(train)} train / {len(val)} val scenes of {path}")
        base: dict[str, float] = {}
        base_scenes: dict[str, list[float]] = {}
        for orientation in orientations:
            cfg = {**to_dict(params.model), "orientation": orientation}
            per_set: dict[str, list[dict]] = {w: [] for w in sets}
            seconds = []
            for seed in seeds:
                t0 = time.perf_counter()
                model = train_model(train, val, domain=name, categories=domain.categories, workspace=domain.ws,
                                    max_objects=domain.max_objects, stacking=domain.stacking,
                                    symmetries=symmetries_of(domain), model_cfg=cfg, train_cfg=to_dict(params.train),
                                    seed=seed).model
                seconds.append(time.perf_counter() - t0)
                if args.save_models is not None:
                    save_model(args.save_models / f"{name}_{orientation}_seed{seed}.pt", model)
                for where, scenes in sets.items():
                    goals = draw_goals(model, [configuration(s) for s in scenes], args.k, solver, sampler, seed)
                    per_set[where].append(score_orientation(scenes, goals.positions, goals.yaws, domain,
                                                            orientation != "none"))
            for where, runs in per_set.items():
                row = {"domain": name, "orientation": orientation, "scenes": where, "seeds": seeds,
                       "train_seconds": float(np.median(seconds))}
                for key in runs[0]:
                    vals = [r[key] for r in runs]
                    if key == "scene_coverage":  # each scene's mean over the seeds, for the paired test
                        row[key] = np.mean(vals, axis=0).tolist()
                        continue
                    row[key] = (vals[0] if isinstance(vals[0], str) or vals[0] is None
                                else float(np.mean(vals)))
                if orientation == "none":
                    base[where] = row["coverage"]
                    base_scenes[where] = row["scene_coverage"]
                ratio = row["coverage"] / base[where] if where in base and base[where] > 0 else None
                row["coverage_vs_none"] = ratio
                test = against_none(row["scene_coverage"], base_scenes[where]) if (
                    orientation != "none" and where in base_scenes) else None
                row["paired_vs_none"] = test
                rows.append(row)
                paired = "" if test is None else (f", closer than none in {test['wins']}/{len(row['scene_coverage'])} "
                                                  f"scenes, Wilcoxon p {test['p']:.2g}")
                print(f"  {orientation:9s} [{where}] coverage {row['coverage']:.4f}"
                      f"{'' if ratio is None else f' ({ratio:.3f}x none{paired})'}  SE(2) {_fmt(row['se2_coverage'], '.4f')}  "
                      f"yaw median {_fmt(row['median_yaw_deg'], '.2f')} deg, within 10 deg "
                      f"{_fmt(row['within_10deg'], '.3f')}, worst {row['worst_category'] or '-'} "
                      f"{_fmt(row['worst_median_deg'], '.2f')}  collision {row['collision_rate']:.3f}  "
                      f"out {row['out_of_workspace_rate']:.3f}  train {row['train_seconds']:.0f} s", flush=True)
    if args.out is not None:
        write_json(args.out, {"rows": rows, "k": args.k, "solver": solver, "lambda": LAMBDA})
    return 0
