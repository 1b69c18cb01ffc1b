"""Stage `evaluate`: every method of the comparison, with every seed of params `seeds`, on both test
sets of a domain (the ablations with the seeds they were trained with, lvdiffusor.config.variant_seeds).

The test sets are the `full` pipeline's test split (the same scenes in every dataset variant)
and the hand-made benchmark layouts (benchmarks/D.json), which no generator produced. Ours,
Ours (unguided), Ours w/o LLM and Ours w/o VLM sample from the models trained with this seed;
Lookup draws with it; DALL-E-Bot-style and Rand-No-Coll, which need no model, are read from stage
`baselines` (data/D/baselines), which drew them with the same seed. Each gives eval.num_samples
goals per test configuration, and every method is scored here the same way. Writes
data/D/eval/goals_seedS.parquet (every goal) and reports/domains/D/eval/seedS.json (the per-scene
scores) for each seed S; stage `compare` puts the seeds together. Each (seed, test set) runs as its
own task in eval.workers processes (the goals are a function of the seed and the scene alone), and
each seed is written and logged to MLflow as its own run once both its test sets are done.
`--seed` restricts the work.
"""

from __future__ import annotations

from lvdiffusor.config import variant_seeds
from lvdiffusor.data import GOALS_SCHEMA, frame_to_scenes, write_table
from lvdiffusor.dataset_variants import VARIANTS, read_variant
from lvdiffusor.domains import Domain
from lvdiffusor.evaluation import make_methods, run_methods
from lvdiffusor.evaluation.lineup import joint_rows
from lvdiffusor.evaluation.config import load_eval_config
from lvdiffusor.evaluation.scoring import TestSetRun, goals_frame
from lvdiffusor.io import write_json
from lvdiffusor.jobs.pipeline import StageContext, stage_main
from lvdiffusor.jobs.stored import read_stored
from lvdiffusor.jobs.testsets import map_seeds_and_test_sets, stage_test_sets, test_set_cost
from lvdiffusor.jobs.tracking import stage_run
from lvdiffusor.names import FULL
from lvdiffusor.paths import Paths


def evaluate_test_set(params, domain: Domain, paths: Paths, seed: int, name: str) -> TestSetRun:
    """Returns every method's goals and scores on test set `name` with `seed` (writes nothing).

    Each method seeds its goals by the seed and the scene's index alone, so a test set gives the
    same goals whether it runs alone, after the other one, or in another process.
    """
    ev = load_eval_config(params["eval"])
    df = read_variant(paths.dataset(FULL))
    train = frame_to_scenes(df[df["split"] == "train"])
    scenes = stage_test_sets(params, domain, paths)[name]
    stored = read_stored(paths.data, seed, name, scenes)
    variants = [v for v in VARIANTS if seed in variant_seeds(params, v)]
    methods = make_methods(params, domain, lambda variant: paths.model(variant, seed), train, baselines=stored,
                           variants=variants, joint=joint_rows(params, domain, paths.root, seed))
    return run_methods(scenes, methods, domain, ev.num_samples, seed, desc=f"evaluate {domain.name} {name}")


def write_seed(params, domain: Domain, paths: Paths, seed: int, runs: dict[str, TestSetRun]) -> dict:
    """Returns the seed's scores after writing them and every method's goals on the test sets `runs`."""
    ev = load_eval_config(params["eval"])
    write_table(goals_frame(runs), paths.eval_goals(seed), GOALS_SCHEMA)
    scores = {
        "domain": domain.name, "seed": seed, "num_samples": ev.num_samples,
        "test_sets": {name: {"scene_ids": [s.id for s in run.scenes],
                             "methods": {k: sc.to_json() for k, sc in run.scores.items()}}
                      for name, run in runs.items()},
    }
    write_json(paths.eval_scores(seed), scores)
    return scores


def summary_line(scores: dict) -> str:
    """Returns one line: the mean coverage of every method on each test set."""
    parts = []
    for name, t in scores["test_sets"].items():
        cov = ", ".join(f"{k} {sum(m['coverage']) / len(m['coverage']):.4f}" for k, m in t["methods"].items())
        parts.append(f"{name} ({len(t['scene_ids'])} scenes): {cov}")
    return f"evaluate {scores['domain']} seed {scores['seed']}: coverage (m^2) " + "; ".join(parts)


def _evaluate_task(task: tuple) -> TestSetRun:
    """evaluate_test_set() of one (seed, test set), in a worker process."""
    return evaluate_test_set(*task)


def logged_metrics(scores: dict) -> dict:
    """Returns the figures of a seed that go to its MLflow run (means over the scenes)."""
    return {name: {k: {"coverage": sum(m["coverage"]) / len(m["coverage"]),
                       "collision_rate": m["collision_rate"],
                       "functional_accuracy": m["functional_accuracy"]}
                   for k, m in t["methods"].items()}
            for name, t in scores["test_sets"].items()}


def main() -> None:
    def add_arguments(p) -> None:
        p.add_argument("--seed", type=int, action="append",
                       help="evaluate only this seed (repeatable; default: params `seeds`)")

    def body(ctx: StageContext) -> None:
        assert ctx.domain is not None and ctx.paths is not None
        seeds = ctx.args.seed or [int(s) for s in ctx.params["seeds"]]
        workers = load_eval_config(ctx.params["eval"]).workers

        sets = stage_test_sets(ctx.params, ctx.domain, ctx.paths)
        # One task per (seed, test set): 3 seeds x 2 sets on 2 cores keep both busy, where 3 seeds
        # on 2 cores left one idle for a third of the stage. Each seed is written and logged as soon
        # as its sets are done.

        def finish(seed: int, runs: dict[str, TestSetRun]) -> None:
            scores = write_seed(ctx.params, ctx.domain, ctx.paths, seed, runs)
            with stage_run("evaluate", ctx.domain.name, ctx.params, extra={"seed": seed}) as mlrun:
                mlrun.log_metrics(logged_metrics(scores))
                mlrun.log_artifact(ctx.paths.eval_scores(seed))
            print(summary_line(scores), flush=True)

        map_seeds_and_test_sets(_evaluate_task, (ctx.params, ctx.domain, ctx.paths), seeds, list(sets), workers,
                                f"evaluate {ctx.domain.name}", finish,
                                costs={n: test_set_cost(s) for n, s in sets.items()})

    stage_main("evaluate", body, add_arguments=add_arguments)


if __name__ == "__main__":
    main()
