"""The test configurations every method is scored on: the test split of the dataset variants.

Each variant file holds the same test scenes (the full pipeline's, docs/ARCHITECTURE.md); this
is checked, so an ablation is never scored on other configurations than ours.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

from lvdiffusor.data import LAYOUT_SCHEMA, SchemaError, check_finite, frame_to_scenes, read_table
from lvdiffusor.names import BENCHMARK, FULL, PIPELINE
from lvdiffusor.scene import Scene


def read_test_scenes(path: str | Path) -> list[Scene]:
    """Returns the test-split scenes of one dataset file (schema and finiteness checked)."""
    df = read_table(path, LAYOUT_SCHEMA)
    df = df[df["split"] == "test"]
    if df.empty:
        raise SchemaError(f"{path}: no scenes of split 'test'")
    check_finite(df, path)
    return frame_to_scenes(df)


def load_test_scenes(dataset_paths: Mapping[str, str | Path], reference: str = FULL) -> list[Scene]:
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

    sets = {PIPELINE: load_test_scenes(dataset_paths)}
    if Path(benchmark).exists():
        sets[BENCHMARK] = load_benchmark(benchmark, domain)[:benchmark_scenes]
    return sets

