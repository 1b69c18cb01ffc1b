"""The test configurations every method is scored on: the test split of the dataset variants.

Each variant file holds the same test scenes (the full pipeline's, docs/ARCHITECTURE.md); this
is checked, so an ablation is never scored on other configurations than ours.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

from lvdiffusor.data import LAYOUT_SCHEMA, SchemaError, check_finite, frame_to_scenes, read_table
from lvdiffusor.scene import Scene


def read_test_scenes(path: str | Path) -> list[Scene]:
    """Returns the test-split scenes of one dataset file (schema and finiteness checked)."""
    df = read_table(path, LAYOUT_SCHEMA)
    df = df[df["split"] == "test"]
    if df.empty:
        raise SchemaError(f"{path}: no scenes of split 'test'")
    check_finite(df, path)
    return frame_to_scenes(df)


def load_test_scenes(dataset_paths: Mapping[str, str | Path], reference: str = "full") -> list[Scene]:
    """Returns the test scenes of the `reference` variant after checking every variant agrees.

    Agreement means the same scene ids, in the same order, with the same objects (category and
    size); a disagreement raises SchemaError naming the file and the scene.
    """
    scenes = {variant: read_test_scenes(path) for variant, path in dataset_paths.items()}
    if reference not in scenes:
        raise SchemaError(f"no {reference!r} dataset among {sorted(scenes)}")
    ref = scenes[reference]
    for variant, other in scenes.items():
        path = dataset_paths[variant]
        if [s.id for s in other] != [s.id for s in ref]:
            missing = sorted({s.id for s in ref} ^ {s.id for s in other})
            raise SchemaError(f"{path}: test scenes differ from the {reference} dataset's (e.g. {missing[:1] or 'order'})")
        for a, b in zip(ref, other):
            if [(o.category, o.width, o.height) for o in a.objects] != [(o.category, o.width, o.height) for o in b.objects]:
                raise SchemaError(f"{path}: scene {b.id}: objects differ from the {reference} dataset's")
    return ref


def load_test_sets(domain, dataset_paths: Mapping[str, str | Path], benchmark: str | Path,
                   benchmark_scenes: int | None = None) -> dict[str, list[Scene]]:
    """Returns the two test sets every method is scored on, in this order: "pipeline", the full
    pipeline's test split (checked to be the same in every dataset variant), and "benchmark", the
    hand-made layouts of `benchmark` (lvdiffusor.evaluation.benchmark), which no generator made;
    the first `benchmark_scenes` of them (None: all). A domain without a benchmark file (a new one,
    say) is scored on the pipeline's split alone."""
    from lvdiffusor.evaluation.benchmark import load_benchmark

    sets = {"pipeline": load_test_scenes(dataset_paths)}
    if Path(benchmark).exists():
        sets["benchmark"] = load_benchmark(benchmark, domain)[:benchmark_scenes]
    return sets


def stage_test_sets(params, domain, paths) -> dict[str, list[Scene]]:
    """Returns load_test_sets() of a stage: the dataset variants and benchmark of `paths` (a
    pipeline.Paths), with params `eval.benchmark_scenes`."""
    from lvdiffusor.datasets import VARIANTS
    from lvdiffusor.evaluation.config import load_eval_config

    ev = load_eval_config(params["eval"])
    return load_test_sets(domain, {v: paths.dataset(v) for v in VARIANTS}, paths.benchmark, ev.benchmark_scenes)


def map_seeds_and_test_sets(fn, args: tuple, seeds, names, workers: int, desc: str, finish) -> None:
    """Runs fn((*args, seed, name)) for every seed and test set as its own task in `workers`
    processes (lvdiffusor.workers.map_tasks; a single task runs here, so that it may use the
    processes itself), the benchmark's set first, as the larger one. `finish(seed, {name: result})`
    is called in this process as soon as every test set of a seed is done."""
    from lvdiffusor.workers import map_tasks

    order = sorted(names, key=lambda n: n != "benchmark")
    tasks = [(*args, s, name) for name in order for s in seeds]
    done: dict = {s: {} for s in seeds}

    def collect(i: int, result) -> None:
        seed, name = tasks[i][-2], tasks[i][-1]
        done[seed][name] = result
        if len(done[seed]) == len(names):
            finish(seed, {n: done[seed].pop(n) for n in names})

    map_tasks(fn, tasks, workers if len(tasks) > 1 else 1, desc=desc, on_result=collect)
