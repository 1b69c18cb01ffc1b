"""The model-free baselines' goals, drawn once per seed by stage `baselines` and read by `evaluate`.

DALL-E-Bot-style and Rand-No-Coll (methods.MODEL_FREE) depend on the test sets, the VLM, the
detector and the seed, never on a model: drawing them in their own stage means that a change of
the sampler, the network or the training reruns only the sampling of the models. For each seed S,
data/D/baselines/ holds

- goals_seedS.parquet: every goal (STORED_GOALS_SCHEMA: the goals table's columns with float64
  poses, so that evaluate scores exactly the goals that were drawn);
- seedS.json: per test set and method, the scene ids, K, the seconds the method took and its
  counters (DALL-E-Bot-style's attempts and rejections).

`evaluate` takes them through StoredMethod, which checks that they were drawn for its scenes and K.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa

from lvdiffusor.data import GOALS_SCHEMA, read_table, write_table
from lvdiffusor.evaluation.metrics import MetricError
from lvdiffusor.evaluation.model_free import MethodResult
from lvdiffusor.evaluation.scoring import TestSetRun, goals_frame, goals_from_frame
from lvdiffusor.io import write_json
from lvdiffusor.scene import Scene

# The goals table's columns, with float64 centres
STORED_GOALS_SCHEMA: dict[str, pa.DataType] = {**GOALS_SCHEMA, "x": pa.float64(), "y": pa.float64(), "yaw": pa.float64()}


def folder(data: Path) -> Path:
    """Returns the baselines' folder of a domain's data folder (data/D/baselines)."""
    return Path(data) / "baselines"


def goals_path(data: Path, seed: int) -> Path:
    return folder(data) / f"goals_seed{int(seed)}.parquet"


def runs_path(data: Path, seed: int) -> Path:
    return folder(data) / f"seed{int(seed)}.json"


def write_seed(data: Path, seed: int, scenes: Mapping[str, Sequence[Scene]],
               results: Mapping[str, Mapping[str, MethodResult]], num_samples: int) -> None:
    """Writes one seed's goals and runs: `results` is {test set: {method: result}} on `scenes`."""
    runs = {name: TestSetRun(list(scenes[name]), {k: r.goals for k, r in per.items()}, {})
            for name, per in results.items()}
    write_table(goals_frame(runs), goals_path(data, seed), STORED_GOALS_SCHEMA)
    write_json(runs_path(data, seed), {
        "seed": int(seed), "num_samples": int(num_samples),
        "test_sets": {name: {"scene_ids": [s.id for s in scenes[name]],
                             "methods": {k: {"seconds": r.seconds, "extras": r.extras} for k, r in per.items()}}
                      for name, per in results.items()},
    })


class StoredMethod:
    """A model-free baseline's goals as stage `baselines` drew them for one seed and test set."""

    def __init__(self, key: str, scene_ids: Sequence[str], result: MethodResult, num_samples: int, source: Path):
        self.key = key
        self.scene_ids = list(scene_ids)
        self.result = result
        self.num_samples = int(num_samples)
        self.source = source

    def generate(self, scenes: Sequence[Scene], num_samples: int, seed: int) -> MethodResult:
        if [s.id for s in scenes] != self.scene_ids or num_samples != self.num_samples:
            raise MetricError(f"{self.source}: {self.key}'s goals were drawn for other test scenes or another K "
                              f"({self.num_samples}); rerun stage baselines (dvc repro)")
        return self.result


def read_stored(data: Path, seed: int, test_set: str, scenes: Sequence[Scene]) -> dict[str, StoredMethod]:
    """Returns {method: StoredMethod} of one seed and test set; MetricError names the file when they are
    missing or drawn for other scenes."""
    path = runs_path(data, seed)
    if not path.exists():
        raise MetricError(f"{path}: no baseline goals for seed {seed}; run stage baselines first (dvc repro)")
    runs = json.loads(path.read_text(encoding="utf-8"))
    block = runs["test_sets"].get(test_set)
    if block is None or block["scene_ids"] != [s.id for s in scenes]:
        raise MetricError(f"{path}: test set {test_set!r} was drawn for other scenes; rerun stage baselines (dvc repro)")
    frame = read_table(goals_path(data, seed), STORED_GOALS_SCHEMA)
    goals = goals_from_frame(frame[frame["test_set"] == test_set], {test_set: list(scenes)})[test_set]
    out = {}
    for key, info in block["methods"].items():
        if key not in goals:
            raise MetricError(f"{goals_path(data, seed)}: no goals of {key} on test set {test_set!r}")
        result = MethodResult([np.asarray(g, dtype=np.float64) for g in goals[key]], float(info["seconds"]),
                              {k: float(v) for k, v in info["extras"].items()})
        out[key] = StoredMethod(key, block["scene_ids"], result, int(runs["num_samples"]), path)
    return out

