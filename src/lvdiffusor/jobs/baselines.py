"""Stage `baselines`: the model-free baselines' goals, DALL-E-Bot-style and Rand-No-Coll, with every
seed of params `seeds`, on both test sets of a domain.

They depend on the test sets, the VLM, the detector and the seed, never on a model, so they are
drawn here once and stage `evaluate` scores them beside the models' goals: a change of the
sampler, the network or the training reruns `evaluate` without drawing the baselines' images
again (DALL-E-Bot-style's images and detections were most of evaluate's time). Each goal is seeded
by the seed, the scene's index and the sample alone, so the goals are those `evaluate` drew
itself before. Each (seed, test set) runs as its own task in eval.workers processes (with a single
task, DALL-E-Bot-style uses the processes instead). Writes data/D/baselines/goals_seedS.parquet and
data/D/baselines/seedS.json (lvdiffusor.jobs.stored) for each seed S; `--seed` restricts the work.
"""

from __future__ import annotations

from lvdiffusor.detect import make_detector
from lvdiffusor.domains import Domain
from lvdiffusor.evaluation.config import load_eval_config
from lvdiffusor.evaluation.model_free import GoalMethod, MethodResult, make_baselines
from lvdiffusor.evaluation.scoring import check_goals
from lvdiffusor.jobs.pipeline import StageContext, stage_main
from lvdiffusor.jobs.stored import write_seed
from lvdiffusor.jobs.testsets import map_seeds_and_test_sets, stage_test_sets, test_set_cost
from lvdiffusor.jobs.tracking import stage_run
from lvdiffusor.paths import Paths
from lvdiffusor.vlm import make_vlm


def build_baselines(params, domain: Domain) -> list[GoalMethod]:
    """Returns the model-free baselines (make_baselines) over the VLM and the detector of params.yaml."""
    return make_baselines(params, domain, make_vlm(params["vlm"], domain), make_detector(params["detector"], domain))


def draw_test_set(params, domain: Domain, paths: Paths, seed: int, name: str) -> dict[str, MethodResult]:
    """Returns {method: result} of the model-free baselines on test set `name` with `seed` (writes nothing)."""
    ev = load_eval_config(params["eval"])
    scenes = stage_test_sets(params, domain, paths)[name]
    out = {}
    for method in build_baselines(params, domain):
        result = method.generate(scenes, ev.num_samples, seed)
        check_goals(method.key, scenes, result, ev.num_samples)
        out[method.key] = result
    return out


def _draw_task(task: tuple) -> dict[str, MethodResult]:
    """draw_test_set() of one (seed, test set), in a worker process."""
    return draw_test_set(*task)


def logged_metrics(results: dict[str, dict[str, MethodResult]]) -> dict:
    """Returns a seed's figures for its MLflow run: every method's counters and seconds per goal, per test set."""
    return {name: {key: {**r.extras, "seconds_per_goal": r.seconds / max(r.num_goals, 1)} for key, r in per.items()}
            for name, per in results.items()}


def summary_line(domain: Domain, seed: int, results: dict[str, dict[str, MethodResult]]) -> str:
    parts = []
    for name, per in results.items():
        bot = per.get("dallebot")
        extra = (f", DALL-E-Bot-style {bot.extras.get('attempts_mean', 0.0):.2f} images per goal, "
                 f"{bot.extras.get('failure_rate', 0.0):.1%} failed") if bot is not None else ""
        parts.append(f"{name} ({len(next(iter(per.values())).goals)} scenes{extra})")
    return f"baselines {domain.name} seed {seed}: " + "; ".join(parts)


def main() -> None:
    def add_arguments(p) -> None:
        p.add_argument("--seed", type=int, action="append",
                       help="draw only this seed (repeatable; default: params `seeds`)")

    def body(ctx: StageContext) -> None:
        assert ctx.domain is not None and ctx.paths is not None
        ev = load_eval_config(ctx.params["eval"])
        seeds = ctx.args.seed or [int(s) for s in ctx.params["seeds"]]
        sets = stage_test_sets(ctx.params, ctx.domain, ctx.paths)

        def finish(seed: int, per_set: dict[str, dict[str, MethodResult]]) -> None:
            write_seed(ctx.paths.data, seed, sets, per_set, ev.num_samples)
            with stage_run("baselines", ctx.domain.name, ctx.params, extra={"seed": seed}) as run:
                run.log_metrics(logged_metrics(per_set))
            print(summary_line(ctx.domain, seed, per_set), flush=True)

        map_seeds_and_test_sets(_draw_task, (ctx.params, ctx.domain, ctx.paths), seeds, list(sets), ev.workers,
                                f"baselines {ctx.domain.name}", finish,
                                costs={n: test_set_cost(s) for n, s in sets.items()})

    stage_main("baselines", body, add_arguments=add_arguments)


if __name__ == "__main__":
    main()
