"""One model per domain, dataset variant and seed: read the dataset, train, write the model and reports.

The work of stage `train` and of `lvd train`, which differ only in how they are called. `lvd train`
opens the MLflow run (lvdiffusor.jobs.tracking.stage_run) and hands it in as `run`: anything with
log_metrics(metrics, step=None) and log_artifact(path, artifact_path=None). Stage `train` runs
`train_seed` in worker processes (lvdiffusor.workers) and logs each finished model with `log_result`
in the parent, so that one process writes to the MLflow store.

Stage `train`: the score-diffusion models of a domain, one per dataset variant and training seed
(paper, Sec. IV-B).

Reads data/D/dataset/V.parquet (split train; val for the validation loss) of every variant;
writes models/D/V/seedS.pt (the self-describing model file, a pure function of data, params and
seed), reports/domains/D/train/V_seedS.json (metrics, with the wall-clock figures) and
reports/domains/D/loss/V_seedS.csv (the loss curve, a DVC plot) for every variant V and each of its
seeds: every seed of params `seeds` for `full`, the first `ablation_seed_count` for the ablations
(lvdiffusor.config.variant_seeds). The models train in train.workers processes (0: one per core;
the same files with any number); each is logged to MLflow as its own run (params, the loss of
every round, the files) when it finishes. `--variant` and `--seed` restrict the work; `lvd train`
does one model by hand.
"""

from __future__ import annotations

import argparse
import csv
import io
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from lvdiffusor.config import to_dict, variant_seeds
from lvdiffusor.data import LAYOUT_SCHEMA, check_finite, frame_to_scenes, read_table
from lvdiffusor.dataset_variants import VARIANTS
from lvdiffusor.diffusion.train import TrainConfig, TrainResult, train_model
from lvdiffusor.diffusion.pose import symmetries_of
from lvdiffusor.domains import Domain
from lvdiffusor.errors import LvdError
from lvdiffusor.io import write_json, write_text
from lvdiffusor.jobs.pipeline import StageContext, stage_main
from lvdiffusor.jobs.tracking import stage_run
from lvdiffusor.paths import Paths
from lvdiffusor.scene import Scene
from lvdiffusor.workers import map_tasks


class RunLog(Protocol):
    def log_metrics(self, metrics: Mapping[str, Any], step: int | None = None) -> None: ...

    def log_artifact(self, path: str | Path, artifact_path: str | None = None) -> None: ...

    def log_dataset(self, path: str | Path, name: str, context: str = "training") -> None: ...


def logged_params(params: Mapping[str, Any], domain: str, variant: str, seed: int) -> dict[str, Any]:
    """Returns the params a training run logs: what dvc.yaml declares for stage `train` (model, train
    and the domain's keys; `seeds` and `ablation_seed_count` replaced by this model's training seed)
    and the variant."""
    from lvdiffusor.config import stage_params

    return {"train_seed": int(seed), "variant": variant,
            **stage_params(params, "train", domain, drop=("seeds", "ablation_seed_count"))}


class DatasetSplitError(LvdError, ValueError):
    """A dataset file has no scenes to train on."""


def read_splits(path: str | Path, domain: Domain) -> tuple[list[Scene], list[Scene]]:
    """Returns (train, val) scenes of a dataset variant file, checked against the schema."""
    df = read_table(path, LAYOUT_SCHEMA)
    check_finite(df, path)
    others = sorted(set(df["domain"]) - {domain.name})
    if others:
        raise DatasetSplitError(f"{path}: holds scenes of domain {others[0]!r}, expected {domain.name!r}")
    scenes = frame_to_scenes(df)
    train = [s for s in scenes if s.meta["split"] == "train"]
    val = [s for s in scenes if s.meta["split"] == "val"]
    if not train:
        raise DatasetSplitError(f"{path}: no scenes with split == 'train'")
    return train, val


def loss_csv(history: list[Mapping[str, Any]]) -> str:
    """Returns the loss curve as CSV (step, epoch, train_loss, val_loss): the stage's DVC plot."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["step", "epoch", "train_loss", "val_loss"])
    for h in history:
        val = h.get("val_loss")
        w.writerow([h["step"], h["epoch"], f"{h['train_loss']:.6g}", "" if val is None else f"{val:.6g}"])
    return buf.getvalue()


def train_variant(params: Mapping[str, Any], domain: Domain, dataset_path: Path, model_path: Path,
                  report_path: Path, loss_path: Path, variant: str, seed: int, resume: bool = False,
                  run: RunLog | None = None) -> TrainResult:
    """Returns the result of training the `variant` model of `domain` with training seed `seed`,
    after writing the model file, the metrics JSON (with the wall-clock figures, which the model
    file never holds) and the loss CSV, each atomically, and logging them to `run`."""
    from lvdiffusor.diffusion.config import load_model_config

    model_cfg = load_model_config(params["model"]).model_dump()
    train, val = read_splits(dataset_path, domain)

    def on_round(row: Mapping[str, Any]) -> None:
        if run is not None:
            run.log_metrics(_losses(row), step=int(row["step"]))

    result = train_model(
        train, val,
        domain=domain.name, categories=domain.categories, workspace=domain.ws,
        max_objects=domain.max_objects, stacking=domain.stacking, symmetries=symmetries_of(domain),
        model_cfg=model_cfg, train_cfg=to_dict(params["train"]),
        seed=int(seed), out_path=model_path, resume=resume, on_round=on_round,
    )
    write_json(report_path, {"variant": variant, "seed": int(seed), **result.metrics, **result.timing})
    write_text(loss_path, loss_csv(result.history))
    if run is not None:
        log_final(run, result.metrics, result.timing, model_path, report_path, loss_path)
        log_dataset(run, dataset_path, domain.name, variant)
    return result


def _losses(row: Mapping[str, Any]) -> dict[str, float]:
    """Returns the losses of one validation round (train_loss, and val_loss where there was one)."""
    return {k: row[k] for k in ("train_loss", "val_loss") if row.get(k) is not None}


def log_dataset(run: RunLog, dataset_path: Path, domain: str, variant: str) -> None:
    """Logs the dataset a model trained on as the run's input, named D/V (e.g. dinner_vanilla/full)."""
    run.log_dataset(dataset_path, name=f"{domain}/{variant}", context="training")


def log_final(run: RunLog, metrics: Mapping[str, Any], timing: Mapping[str, Any],
              model_path: Path, report_path: Path, loss_path: Path) -> None:
    """Logs a finished model's final figures and its three files to `run`."""
    run.log_metrics({f"final_{k}": v for k, v in {**metrics, **timing}.items()})
    run.log_artifact(model_path, artifact_path="model")
    run.log_artifact(report_path)
    run.log_artifact(loss_path)


@dataclass(frozen=True)
class SeedTask:
    """One model of stage `train`: what a worker process needs to train it (all picklable)."""

    params: Any  # the params (a DictConfig or a mapping)
    domain: Domain
    variant: str
    seed: int
    dataset: Path
    model: Path
    report: Path
    loss: Path


@dataclass(frozen=True)
class SeedResult:
    """What a worker hands back: the figures of the model it wrote (not the model itself)."""

    variant: str
    seed: int
    metrics: dict[str, Any] = field(default_factory=dict)
    timing: dict[str, Any] = field(default_factory=dict)
    history: list[dict[str, Any]] = field(default_factory=list)


def train_seed(task: SeedTask) -> SeedResult:
    """Trains one model of a SeedTask and writes its files (run in a worker process)."""
    r = train_variant(task.params, task.domain, task.dataset, task.model, task.report, task.loss,
                      task.variant, task.seed)
    return SeedResult(task.variant, task.seed, dict(r.metrics), dict(r.timing), [dict(h) for h in r.history])


def log_result(run: RunLog, task: SeedTask, result: SeedResult) -> None:
    """Logs a model trained by `train_seed` to `run`: the loss of every round, log_final, and the dataset."""
    for row in result.history:
        run.log_metrics(_losses(row), step=int(row["step"]))
    log_final(run, result.metrics, result.timing, task.model, task.report, task.loss)
    log_dataset(run, task.dataset, task.domain.name, task.variant)


def summary_line(domain: str, variant: str, result: TrainResult | SeedResult) -> str:
    """Returns the one-line summary printed at the end of a training run."""
    m, t = result.metrics, result.timing
    val = f"{m['val_loss']:.4f}" if m.get("val_loss") is not None else "n/a"
    return (f"train {domain}/{variant}: {m['epochs']} epochs, {m['steps']} steps in {t['seconds']:.1f} s "
            f"({t['scenes_per_s']} scenes/s), train loss {m['train_loss']:.4f}, val loss {val} (best at step "
            f"{m['best_step']}), {m['parameters']} parameters, stopped by {m['stopped_by']}")


def tasks_of(params: Mapping[str, Any], domain: Domain, paths: Paths, variants: list[str],
             seeds: list[int] | None = None) -> list[SeedTask]:
    """Returns one task per (variant, seed), in that order: the seeds `seeds` for every variant, or
    by default each variant's own (variant_seeds)."""
    return [SeedTask(params, domain, v, int(s), paths.dataset(v), paths.model(v, s),
                     paths.train_metrics(v, s), paths.loss_curve(v, s))
            for v in variants for s in (seeds if seeds is not None else variant_seeds(params, v))]


def train(params: Mapping[str, Any], domain: Domain, paths: Paths, variants: list[str],
          seeds: list[int] | None = None) -> list[str]:
    """Returns one summary line per model after training and logging every (variant, seed) model of tasks_of()."""
    tasks = tasks_of(params, domain, paths, variants, seeds)
    workers = TrainConfig.from_mapping(params["train"]).workers

    def log(i: int, result: SeedResult) -> None:
        t = tasks[i]
        logged = logged_params(params, domain.name, t.variant, t.seed)
        with stage_run(f"train_{t.variant}", domain.name, params, logged=logged) as run:
            log_result(run, t, result)
        print(summary_line(domain.name, t.variant, result) + f" (seed {t.seed})", flush=True)

    # Every model takes the same steps: equal costs (nine models on two cores run in three processes).
    results = map_tasks(train_seed, tasks, workers, desc=f"train {domain.name}", on_result=log,
                        costs=[1.0] * len(tasks))
    return [summary_line(domain.name, t.variant, r) + f" (seed {t.seed})" for t, r in zip(tasks, results)]


def main() -> None:
    def add_arguments(p: argparse.ArgumentParser) -> None:
        p.add_argument("--variant", choices=VARIANTS, action="append",
                       help="train only this variant (repeatable; default: every variant)")
        p.add_argument("--seed", type=int, action="append",
                       help="train this training seed for every variant (repeatable; default: params `seeds` "
                            "for full, the first ablation_seed_count of them for the ablations)")

    def body(ctx: StageContext) -> None:
        assert ctx.domain is not None and ctx.paths is not None
        variants = ctx.args.variant or list(VARIANTS)
        lines = train(ctx.params, ctx.domain, ctx.paths, variants, ctx.args.seed)
        print(f"train {ctx.domain.name}: {len(lines)} model{'s' if len(lines) != 1 else ''}")

    stage_main("train", body, add_arguments=add_arguments)


if __name__ == "__main__":
    main()
