"""Executing a set of scenes: the goals of the trained model, their repair, initial
arrangements, goal checks, episodes and their images. `execute_model` is the chain the
`execute` stage and `lvd execute` share.

Stage `execute`: the paper's test-time rearrangement (Algorithm 1) of one domain in pybullet.

The execution split: sim.num_scenes test scenes of the `full` dataset drawn at random with
sim.scene_seed (not the first ones, which the planner was debugged on) start from a seeded, cluttered
arrangement of their objects; the `full` model gives their goals (params `sampler`). Writes
reports/domains/D/execution.json (DVC metrics) and reports/domains/D/execution/ (before/after PNGs per scene,
one GIF), and logs them to MLflow.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from tqdm import tqdm

from lvdiffusor.data import frame_to_scenes
from lvdiffusor.dataset_variants import read_variant
from lvdiffusor.diffusion.sampler_config import load_sampler_config
from lvdiffusor.domains import Domain
from lvdiffusor.errors import LvdError
from lvdiffusor.io import atomic_dir, write_bytes, write_json
from lvdiffusor.jobs.pipeline import StageContext, stage_main
from lvdiffusor.jobs.tracking import stage_run
from lvdiffusor.names import FULL
from lvdiffusor.paths import Paths
from lvdiffusor.scene import Scene
from lvdiffusor.sim import load_sim_config, summarize
from lvdiffusor.sim.arrange import initial_arrangement
from lvdiffusor.sim.config import SimConfig
from lvdiffusor.sim.episode import GoalError, InitialPoseError, check_goals, check_initial, run_episode
from lvdiffusor.sim.goal_repair import repair_goals
from lvdiffusor.sim.metrics import EpisodeResult
from lvdiffusor.sim.render import gif_bytes
from lvdiffusor.workers import map_tasks


@dataclass
class Execution:
    """The episodes of a scene set, the scenes rejected before execution (id -> why), and the
    goal repair's figures ({goals, goals_repaired, mean_repair_m}; empty when it is off)."""

    results: list[EpisodeResult] = field(default_factory=list)
    rejected: dict[str, str] = field(default_factory=dict)
    repaired: dict[str, Any] = field(default_factory=dict)


def execute_model(model_path: Path, domain: Domain, scenes: Sequence[Scene], sampler: Mapping[str, Any],
                  cfg: SimConfig, seed: int, *, strict: bool = False, images: bool = False,
                  gif_scene: int | None = None, gui: bool = False, allow_unfinished: bool = False) -> Execution:
    """Returns the execution of one goal per scene from the model at `model_path`.

    The goals (x, y, yaw per object; a position-only model's keep each scene's yaws) are sampled
    with the `sampler` block of params.yaml as it is (its `name` is the solver), repaired when
    `cfg.repair_goals` says so, then executed from the scenes' poses (a seeded cluttered
    arrangement where they have none, at random yaws when sim.arrangement.random_yaw). A scene whose start or goal cannot be
    executed is rejected with why; with `strict`, the first such scene raises an LvdError
    before anything runs (the user's own input). The checkpoint of a training that has not
    ended raises diffusion's UnfinishedModelError unless `allow_unfinished` (`lvd execute
    --allow-unfinished`; the stage has no such choice).
    """
    from lvdiffusor.diffusion import draw_goals, load_model

    model = load_model(model_path, allow_unfinished=allow_unfinished)
    drawn = draw_goals(model, scenes, num_samples=1, solver=sampler["name"], solver_cfg=sampler, seed=seed)
    goals = [np.concatenate([xy[0], yaw[0][:, None]], axis=1) for xy, yaw in zip(drawn.positions, drawn.yaws)]
    repaired: dict[str, Any] = {}
    if cfg.repair_goals:
        goals, repaired = repair_goals(domain, list(scenes), goals)
    ready, rejected = prepare(scenes, goals, domain, cfg, seed)
    if strict and rejected:
        raise LvdError(next(iter(rejected.values())))
    results = run_episodes(ready, domain, cfg, seed, images=images, gif_scene=gif_scene, gui=gui)
    return Execution(results, rejected, repaired)


def prepare(scenes: Sequence[Scene], goals: Sequence[np.ndarray], domain: Domain, cfg: SimConfig,
            seed: int) -> tuple[list[tuple[Scene, np.ndarray]], dict[str, str]]:
    """Returns the (initial scene, goal) pairs that can run, and the rejected ones with why."""
    ready, rejected = [], {}
    for k, (scene, goal) in enumerate(zip(scenes, goals)):
        try:
            initial = initial_arrangement(scene, domain, cfg.arrangement, (seed, k))
            check_initial(domain, initial)
            ready.append((initial, check_goals(domain, initial, goal)))
        except (GoalError, InitialPoseError) as err:
            rejected[scene.id] = str(err)
    return ready, rejected


def run_episodes(ready: Sequence[tuple[Scene, np.ndarray]], domain: Domain, cfg: SimConfig, seed: int, *,
            images: bool = False, gif_scene: int | None = None, gui: bool = False) -> list[EpisodeResult]:
    """Returns one EpisodeResult per prepared scene, in order, with a progress bar.

    Every episode builds its own world from its arguments alone, so they run in sim.workers
    processes (in this one with the GUI, which shows one world) with the same results."""
    tasks = [(domain, initial, goal, cfg, seed, images, k == gif_scene) for k, (initial, goal) in enumerate(ready)]
    if gui:
        return [run_episode(domain, initial, goal, cfg, seed, images=images, gif=gif, gui=True)
                for domain, initial, goal, cfg, seed, images, gif in tqdm(tasks, desc=f"execute {domain.name}",
                                                                           unit="scene", disable=None)]
    return map_tasks(_episode_task, tasks, cfg.workers, desc=f"execute {domain.name}")


def _episode_task(task: tuple) -> EpisodeResult:
    """run_episode() of one prepared scene, in a worker process."""
    domain, initial, goal, cfg, seed, images, gif = task
    return run_episode(domain, initial, goal, cfg, seed, images=images, gif=gif)


def write_images(results: Sequence[EpisodeResult], folder: Path, frame_seconds: float) -> list[Path]:
    """Writes <scene>_before.png / <scene>_after.png and episode.gif; returns the paths."""
    import io

    written = []
    for r in results:
        for name, img in (("before", r.before), ("after", r.after)):
            if img is None:
                continue
            buf = io.BytesIO()
            img.save(buf, format="PNG")
            path = folder / f"{r.scene_id}_{name}.png"
            write_bytes(path, buf.getvalue())
            written.append(path)
        if r.frames:
            path = folder / "episode.gif"
            write_bytes(path, gif_bytes(r.frames, frame_seconds))
            written.append(path)
    return written


def execution_split(test: Sequence[Scene], count: int, seed: int) -> list[Scene]:
    """Returns `count` of the test scenes (all where there are fewer), drawn without replacement
    with `seed` and kept in the test split's order."""
    if len(test) <= count:
        return list(test)
    picked = np.random.default_rng(seed).choice(len(test), size=count, replace=False)
    return [test[i] for i in sorted(int(i) for i in picked)]


def execute(params, domain: Domain, paths: Paths) -> dict:
    """Returns the execution metrics after writing execution.json and the images."""
    cfg = load_sim_config(params["sim"])
    df = read_variant(paths.dataset(FULL))
    test = frame_to_scenes(df[df["split"] == "test"])
    scenes = execution_split(test, cfg.num_scenes, cfg.scene_seed)
    if not scenes:
        raise LvdError(f"{paths.dataset(FULL)}: no test scenes to execute")
    # The objects only, without the test layout's centres or yaws: each scene starts from a seeded
    # cluttered arrangement of them, and a position-only model's goals hold them upright.
    objects_only = [s.with_poses(np.column_stack([s.positions() * float("nan"), np.zeros(len(s))]))
                    for s in scenes]
    run = execute_model(paths.model(FULL, int(params["seeds"][0])), domain, objects_only,
                        load_sampler_config(params["sampler"]).model_dump(), cfg,
                        int(params["seed"]), images=True, gif_scene=0)
    metrics = summarize(run.results, run.rejected)
    metrics.update(run.repaired)
    # The tolerances success was measured with (the report's table header says them).
    metrics["success_tolerance_m"] = cfg.success_tolerance
    metrics["success_yaw_tolerance_deg"] = cfg.success_yaw_tolerance_deg
    metrics["rejected"] = run.rejected
    metrics["execution_split"] = {"seed": cfg.scene_seed, "test_scenes": len(test), "scenes": [s.id for s in scenes]}
    with atomic_dir(paths.domain_reports.execution_images) as tmp:
        write_images(run.results, tmp, cfg.render.gif_frame_steps * cfg.time_step)
    write_json(paths.domain_reports.execution, metrics)
    return metrics


def summary_line(domain: str, m: dict) -> str:
    return (
        f"execute {domain}: {m['objects']} objects in {m['scenes']} scenes, "
        f"{100 * m['success_rate']:.1f}% within tolerance (median yaw error {m['median_yaw_error_deg']:.1f} degrees), "
        f"{m['knocked_over']} knocked over, "
        f"{m['left_table']} off the table, {m['rejected_scenes']} rejected, "
        f"{m['episodes_per_minute']:.1f} episodes/min"
    )


def body(ctx: StageContext) -> None:
    assert ctx.domain is not None and ctx.paths is not None
    with stage_run("execute", ctx.domain.name, ctx.params) as run:
        metrics = execute(ctx.params, ctx.domain, ctx.paths)
        run.log_metrics({k: v for k, v in metrics.items() if k not in ("per_scene", "rejected")})
        run.log_artifact(ctx.paths.domain_reports.execution)
        run.log_artifacts(ctx.paths.domain_reports.execution_images, artifact_path="execution")
    print(summary_line(ctx.domain.name, metrics))


def main() -> None:
    stage_main("execute", body)


if __name__ == "__main__":
    main()
