"""Stage `joint`: one model for many functions (issue 32), trained on every domain at once.

Reads data/joint/D.parquet (stage dataset's share of each domain: the train and val scenes of its
`full` dataset; val for the validation loss) and data/joint/D.json (what the model needs of the
domain: its function, categories, workspace) of every domain of params `domain_names`, and trains,
with every seed of params `seeds`:

- models/joint/all/seedS.pt, on every domain;
- models/joint/without_D/seedS.pt for each D of params joint.held_out that runs (the composition
  study: a function it never saw, scored on D's test sets by stage `evaluate`), with the first
  joint.held_out_seeds of the seeds.

Each is lvdiffusor.diffusion.train.train_joint with params.yaml's model and train blocks, the steps
of joint.steps and the conditioning of joint.conditioning; reports/joint/train/NAME_seedS.json
holds its metrics (with the wall-clock figures) and reports/joint/loss/NAME_seedS.csv its loss
curve. The models train in train.workers processes (the same files with any number), each logged
to MLflow as its own run of the experiment lvdiffusor-joint.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lvdiffusor.config import stage_params, to_dict
from lvdiffusor.diffusion.joint import JOINT, JointConfig, joint_models, joint_seeds
from lvdiffusor.diffusion.train import TrainConfig, train_joint
from lvdiffusor.functions import FunctionDomain
from lvdiffusor.io import write_json, write_text
from lvdiffusor.jobs.pipeline import StageContext, stage_main
from lvdiffusor.jobs.tracking import stage_run
from lvdiffusor.jobs.train import log_final, loss_csv, read_splits, summary_line
from lvdiffusor.names import FULL
from lvdiffusor.paths import JointPaths, Paths
from lvdiffusor.workers import map_tasks


@dataclass(frozen=True)
class JointTask:
    """One joint model: its name (all, without_D), the domains it trains on, and its files."""

    params: Any
    name: str
    domains: tuple[FunctionDomain, ...]
    seed: int
    model: Path
    report: Path
    loss: Path
    datasets: tuple[Path, ...]


@dataclass(frozen=True)
class JointResult:
    name: str
    seed: int
    metrics: dict[str, Any] = field(default_factory=dict)
    timing: dict[str, Any] = field(default_factory=dict)
    history: list[dict[str, Any]] = field(default_factory=list)


def tasks_of(params: Mapping[str, Any], root: Path, seeds: Sequence[int] | None = None) -> list[JointTask]:
    """Returns one task per (joint model, seed), in joint_models()' order."""
    paths = JointPaths(root)
    models = joint_models(params)
    read = {d: FunctionDomain.read(Paths(root, d).joint_domain) for d in dict.fromkeys(d for ds in models.values() for d in ds)}
    tasks = []
    for name, domains in models.items():
        for seed in seeds if seeds is not None else joint_seeds(params, name):
            tasks.append(JointTask(params, name, tuple(read[d] for d in domains), int(seed),
                                   paths.model(name, seed), paths.train_metrics(name, seed),
                                   paths.loss_curve(name, seed),
                                   tuple(Paths(root, d).joint_share for d in domains)))
    return tasks


def train_task(task: JointTask) -> JointResult:
    """Trains one joint model and writes its files (run in a worker process)."""
    from lvdiffusor.diffusion.config import load_model_config

    cfg = JointConfig.from_mapping(to_dict(task.params["joint"]))
    splits = {d.name: read_splits(p, d) for d, p in zip(task.domains, task.datasets)}
    result = train_joint(splits, list(task.domains), conditioning=cfg.conditioning, function_dim=cfg.function_dim,
                         hand=cfg.hand,
                         model_cfg=load_model_config(task.params["model"]).model_dump(),
                         train_cfg={**to_dict(task.params["train"]), "steps": cfg.steps},
                         seed=task.seed, out_path=task.model)
    write_json(task.report, {"model": task.name, "domains": [d.name for d in task.domains], "seed": task.seed,
                             "conditioning": cfg.conditioning, "hand": cfg.hand, **result.metrics, **result.timing})
    write_text(task.loss, loss_csv(result.history))
    return JointResult(task.name, task.seed, dict(result.metrics), dict(result.timing),
                       [dict(h) for h in result.history])


def train_all(params: Mapping[str, Any], root: Path, seeds: Sequence[int] | None = None) -> list[str]:
    """Returns one summary line per joint model after training and logging each of tasks_of()."""
    tasks = tasks_of(params, root, seeds)
    workers = TrainConfig.from_mapping(params["train"]).workers

    def log(i: int, result: JointResult) -> None:
        t = tasks[i]
        logged = {**stage_params(params, "joint", drop=("seeds",)), "train_seed": t.seed, "model": t.name}
        with stage_run(f"joint_{t.name}", JOINT, params, logged=logged) as run:
            for row in result.history:
                run.log_metrics({k: row[k] for k in ("train_loss", "val_loss") if row.get(k) is not None},
                                step=int(row["step"]))
            log_final(run, result.metrics, result.timing, t.model, t.report, t.loss)
            for d, p in zip(t.domains, t.datasets):
                run.log_dataset(p, name=f"{d.name}/{FULL}", context="training")
        print(summary_line(JOINT, t.name, result) + f" (seed {t.seed})", flush=True)

    results = map_tasks(train_task, tasks, workers, desc="train joint", on_result=log, costs=[1.0] * len(tasks))
    return [summary_line(JOINT, t.name, r) + f" (seed {t.seed})" for t, r in zip(tasks, results)]


def main() -> None:
    def add_arguments(p) -> None:
        p.add_argument("--seed", type=int, action="append",
                       help="train only this training seed (repeatable; default: params `seeds`)")

    def body(ctx: StageContext) -> None:
        from lvdiffusor.config import repo_root

        lines = train_all(ctx.params, repo_root(), ctx.args.seed)
        print(f"joint: {len(lines)} model{'s' if len(lines) != 1 else ''}")

    stage_main("joint", body, per_domain=False, add_arguments=add_arguments)


if __name__ == "__main__":
    main()
