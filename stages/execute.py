"""Stage `execute`: the paper's test-time rearrangement (Algorithm 1) of one domain in pybullet.

The first sim.num_scenes test scenes of the `full` dataset start from a seeded, cluttered
arrangement of their objects; the `full` model gives their goals (params `sampler`). Writes
reports/domains/D/execution.json (DVC metrics) and reports/domains/D/execution/ (before/after PNGs per scene,
one GIF), and logs them to MLflow.
"""

from __future__ import annotations

from lvdiffusor.data import frame_to_scenes
from lvdiffusor.datasets import read_variant
from lvdiffusor.diffusion.sampler_config import load_sampler_config
from lvdiffusor.domains import Domain
from lvdiffusor.errors import LvdError
from lvdiffusor.io import atomic_dir, write_json
from lvdiffusor.pipeline import Paths, StageContext, stage_main
from lvdiffusor.sim import load_sim_config, summarize
from lvdiffusor.sim.execution import execute_model, write_images
from lvdiffusor.tracking import stage_run


def execute(params, domain: Domain, paths: Paths) -> dict:
    """Returns the execution metrics after writing execution.json and the images."""
    cfg = load_sim_config(params["sim"])
    df = read_variant(paths.dataset("full"))
    scenes = frame_to_scenes(df[df["split"] == "test"])[: cfg.num_scenes]
    if not scenes:
        raise LvdError(f"{paths.dataset('full')}: no test scenes to execute")
    # The objects only: each scene starts from a seeded cluttered arrangement of them.
    objects_only = [s.with_positions(s.positions() * float("nan")) for s in scenes]
    run = execute_model(paths.model("full", int(params["seeds"][0])), domain, objects_only, load_sampler_config(params["sampler"]).model_dump(), cfg,
                        int(params["seed"]), images=True, gif_scene=0)
    metrics = summarize(run.results, run.rejected)
    metrics.update(run.repaired)
    metrics["rejected"] = run.rejected
    with atomic_dir(paths.reports / "execution") as tmp:
        write_images(run.results, tmp, cfg.render.gif_frame_steps * cfg.time_step)
    write_json(paths.reports / "execution.json", metrics)
    return metrics


def summary_line(domain: str, m: dict) -> str:
    return (
        f"execute {domain}: {m['objects']} objects in {m['scenes']} scenes, "
        f"{100 * m['success_rate']:.1f}% within tolerance, {m['knocked_over']} knocked over, "
        f"{m['left_table']} off the table, {m['rejected_scenes']} rejected, "
        f"{m['episodes_per_minute']:.1f} episodes/min"
    )


def body(ctx: StageContext) -> None:
    assert ctx.domain is not None and ctx.paths is not None
    with stage_run("execute", ctx.domain.name, ctx.params) as run:
        metrics = execute(ctx.params, ctx.domain, ctx.paths)
        run.log_metrics({k: v for k, v in metrics.items() if k not in ("per_scene", "rejected")})
        run.log_artifact(ctx.paths.reports / "execution.json")
        run.log_artifacts(ctx.paths.reports / "execution", artifact_path="execution")
    print(summary_line(ctx.domain.name, metrics))


def main() -> None:
    stage_main("execute", body)


if __name__ == "__main__":
    main()
