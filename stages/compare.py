"""Stage `compare`: the seeds of a domain's evaluation put together, per test set.

Reads reports/domains/D/eval/seedS.json and data/D/eval/goals_seedS.parquet of every seed in params
`seeds`, the test sets (the full pipeline's test split and benchmarks/D.json). Writes
reports/domains/D/metrics.json: for every method the mean and 95% interval over the seeds of the coverage
score, single-goal distance, functional accuracy, collision and out-of-workspace rates, the
marginal KL and Jensen-Shannon divergences of each category pair, the paired Wilcoxon test of
ours against it over the scenes, and the divergences' sensitivity to the density estimate;
and the figures (reports/domains/D/figures/, swapped in whole).
"""

from __future__ import annotations

import json
from pathlib import Path

from lvdiffusor.data import GOALS_SCHEMA, read_table
from lvdiffusor.domains import Domain
from lvdiffusor.evaluation import KLConfig, aggregate_test_set
from lvdiffusor.evaluation.aggregate import beats
from lvdiffusor.evaluation.figures import write_test_set_figures, write_time_chart
from lvdiffusor.evaluation.metrics import MetricError
from lvdiffusor.evaluation.scoring import MethodScores, goals_from_frame
from lvdiffusor.evaluation.config import load_eval_config
from lvdiffusor.evaluation.testset import stage_test_sets
from lvdiffusor.io import atomic_dir, write_json
from lvdiffusor.pipeline import Paths, StageContext, stage_main
from lvdiffusor.tracking import stage_run
from lvdiffusor.workers import map_tasks



def read_seed(paths: Paths, seed: int, sets: dict) -> tuple[dict, dict]:
    """Returns ({test set: {method: MethodScores}}, {test set: {method: goals}}) of one seed."""
    path = paths.eval_scores(seed)
    data = json.loads(path.read_text(encoding="utf-8"))
    scores = {}
    for name, scenes in sets.items():
        t = data["test_sets"].get(name)
        if t is None or t["scene_ids"] != [s.id for s in scenes]:
            raise MetricError(f"{path}: test set {name!r} does not hold the scenes it is compared on; rerun evaluate")
        scores[name] = {k: MethodScores.from_json(m) for k, m in t["methods"].items()}
    goals = goals_from_frame(read_table(paths.eval_goals(seed), GOALS_SCHEMA), sets)
    return scores, goals


def _inputs(params, domain: Domain, paths: Paths) -> tuple[list[int], KLConfig, dict, dict]:
    """Returns (seeds, KL config, {test set: scenes}, {seed: read_seed()})."""
    ev = load_eval_config(params["eval"])
    seeds = [int(s) for s in params["seeds"]]
    sets = stage_test_sets(params, domain, paths)
    return seeds, KLConfig.from_params(ev.kl.model_dump()), sets, {s: read_seed(paths, s, sets) for s in seeds}


def compare_test_set(params, domain: Domain, paths: Paths, name: str, folder: Path) -> dict:
    """Returns test set `name`'s metrics over the seeds after writing its figures into `folder`.

    Its figures are drawn in the same process, so the heat maps reuse the aggregate's KDEs."""
    ev = load_eval_config(params["eval"])
    seeds, kl_cfg, sets, per_seed = _inputs(params, domain, paths)
    metrics = aggregate_test_set(sets[name], domain, {s: per_seed[s][0][name] for s in seeds},
                                 {s: per_seed[s][1][name] for s in seeds}, kl_cfg)
    write_test_set_figures(name, metrics, sets[name], per_seed[seeds[0]][1][name], domain, kl_cfg, folder,
                           ev.gallery_scenes)
    return metrics


def _compare_task(task: tuple) -> dict:
    """compare_test_set() of one test set, in a worker process."""
    return compare_test_set(*task)


def compare(params, domain: Domain, paths: Paths) -> dict:
    """Returns metrics.json's content after writing it and the figures.

    The test sets are independent: each is aggregated, and its figures drawn, as its own task in
    eval.workers processes, the largest first (the same files with any number of them)."""
    ev = load_eval_config(params["eval"])
    seeds = [int(s) for s in params["seeds"]]
    sets = stage_test_sets(params, domain, paths)
    names = sorted(sets, key=lambda n: -len(sets[n]))
    with atomic_dir(paths.reports / "figures") as tmp:
        done = map_tasks(_compare_task, [(params, domain, paths, n, Path(tmp)) for n in names], ev.workers,
                         desc=f"compare {domain.name}")
        metrics = {
            "domain": domain.name, "title": domain.title, "seeds": seeds, "num_samples": ev.num_samples,
            "test_sets": {n: done[names.index(n)] for n in sets},
        }
        write_time_chart(metrics, domain, Path(tmp))
    write_json(paths.reports / "metrics.json", metrics)
    return metrics


def summary_line(metrics: dict) -> str:
    """Returns one line: ours' coverage per test set and how many methods it significantly beats."""
    parts = []
    for name, t in metrics["test_sets"].items():
        ours = t["methods"].get("ours")
        if ours is None:
            continue
        beaten = [k for k, test in ours["vs"].items() if beats(test["coverage"])]
        parts.append(f"{name}: ours {ours['coverage']['mean']:.4f} m^2, functional {ours['functional_accuracy']['mean']:.3f}, "
                     f"collisions {ours['collision_rate']['mean']:.3f}; significantly better than {len(beaten)} of "
                     f"{len(t['methods']) - 1} methods")
    return f"compare {metrics['domain']} over seeds {metrics['seeds']}: " + "; ".join(parts)


def main() -> None:
    def body(ctx: StageContext) -> None:
        assert ctx.domain is not None and ctx.paths is not None
        with stage_run("compare", ctx.domain.name, ctx.params) as run:
            metrics = compare(ctx.params, ctx.domain, ctx.paths)
            run.log_metrics({name: {k: {"coverage": m["coverage"]["mean"], "collision_rate": m["collision_rate"]["mean"],
                                        "functional_accuracy": m["functional_accuracy"]["mean"]}
                                    for k, m in t["methods"].items()} for name, t in metrics["test_sets"].items()})
            run.log_artifact(ctx.paths.reports / "metrics.json")
            run.log_artifacts(ctx.paths.reports / "figures", artifact_path="figures")
        print(summary_line(metrics))

    stage_main("compare", body)


if __name__ == "__main__":
    main()
