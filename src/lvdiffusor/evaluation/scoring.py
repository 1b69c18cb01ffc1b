"""Runs every method on the same test configurations with one seed and scores each goal layout.

One `TestSetRun` per test set and seed: the goals of every method (K per test scene) and their
scores, per scene (coverage, single-goal distance) and over all layouts (functional accuracy,
collision and out-of-workspace rates). The stage `evaluate` writes one per seed; `compare`
(lvdiffusor.evaluation.aggregate) puts the seeds together.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import pandas as pd
from tqdm import tqdm

from lvdiffusor.domains import Domain
from lvdiffusor.evaluation.metrics import (
    MetricError,
    collision_rate,
    functional_accuracy,
    goal_scenes,
    goal_scores,
    out_of_workspace_rate,
)
from lvdiffusor.evaluation.model_free import GoalMethod, MethodResult
from lvdiffusor.scene import Scene

RATES = ("functional_accuracy", "collision_rate", "out_of_workspace_rate")


@dataclass
class MethodScores:
    """One method's scores on one test set with one seed."""

    coverage: list[float]  # per test scene: min over K of the matching distance (m^2)
    goal_distance: list[float]  # per test scene: mean over K of the matching distance (m^2)
    rates: dict[str, float]  # RATES over all K x scenes layouts
    time_per_goal_s: float
    extras: dict[str, float] = field(default_factory=dict)  # method-specific counters

    def to_json(self) -> dict:
        return {"coverage": self.coverage, "goal_distance": self.goal_distance, **self.rates,
                "time_per_goal_s": self.time_per_goal_s, "extras": self.extras}

    @classmethod
    def from_json(cls, d: dict) -> MethodScores:
        return cls(list(d["coverage"]), list(d["goal_distance"]), {k: float(d[k]) for k in RATES},
                   float(d["time_per_goal_s"]), dict(d.get("extras", {})))


@dataclass
class TestSetRun:
    """The goals and scores of every method on one test set, with one seed."""

    scenes: list[Scene]
    goals: dict[str, list[np.ndarray]]  # method -> per scene, K x N_i x 3 poses (x, y in m, yaw in rad)
    scores: dict[str, MethodScores]

    def layouts(self, key: str) -> list[Scene]:
        """Returns every goal layout of method `key` as scenes (scene by scene, K each)."""
        return [g for s, xy in zip(self.scenes, self.goals[key]) for g in goal_scenes(s, xy)]


def check_goals(key: str, scenes: Sequence[Scene], result: MethodResult, num_samples: int) -> None:
    """Raises MetricError naming the method and scene whose goals are not K x N x 3 finite poses."""
    if len(result.goals) != len(scenes):
        raise MetricError(f"method {key}: goals for {len(result.goals)} scenes, expected {len(scenes)}")
    for scene, g in zip(scenes, result.goals):
        if g.shape != (num_samples, len(scene), 3):
            raise MetricError(f"method {key}: scene {scene.id}: goals of shape {g.shape}, "
                              f"expected ({num_samples}, {len(scene)}, 3): x, y and yaw")
        if not np.isfinite(g).all():
            raise MetricError(f"method {key}: scene {scene.id}: goals are not finite")


def layout_rates(layouts: Sequence[Scene], domain: Domain) -> dict[str, float]:
    """Returns the functional accuracy, collision and out-of-workspace rates of layouts."""
    return {
        "functional_accuracy": functional_accuracy(layouts, domain),
        "collision_rate": collision_rate(layouts, domain),
        "out_of_workspace_rate": out_of_workspace_rate(layouts, domain),
    }


def run_methods(scenes: Sequence[Scene], methods: Sequence[GoalMethod], domain: Domain, num_samples: int,
                seed: int, desc: str = "") -> TestSetRun:
    """Returns every method's K goals per test scene (all with `seed`) and their scores."""
    if not scenes:
        raise MetricError(f"domain {domain.name}: no test scenes to evaluate on")
    scenes = list(scenes)
    goals, scores = {}, {}
    for method in tqdm(methods, desc=desc or f"evaluate {domain.name}", unit="method", disable=None):
        result = method.generate(scenes, num_samples, seed)
        check_goals(method.key, scenes, result, num_samples)
        goals[method.key] = result.goals
        scores[method.key] = score_goals(scenes, result.goals, domain, result.seconds / result.num_goals,
                                         dict(result.extras))
    return TestSetRun(scenes, goals, scores)


def score_goals(scenes: Sequence[Scene], goals: Sequence[np.ndarray], domain: Domain, time_per_goal_s: float,
                extras: dict[str, float]) -> MethodScores:
    """Returns the scores of one method's goals (per scene K x N_i x 3 poses) on `scenes`: run_methods'
    scoring of the goals as emitted, and lvdiffusor.evaluation.treatment's of the treated goals.
    Coverage and distance are of the positions (the paper's); the rates of the boxes as turned."""
    layouts = [g for s, poses in zip(scenes, goals) for g in goal_scenes(s, poses)]
    scores = [goal_scores(s, np.asarray(g)[..., :2]) for s, g in zip(scenes, goals)]
    return MethodScores(
        [cs for cs, _ in scores],
        [md for _, md in scores],
        layout_rates(layouts, domain),
        time_per_goal_s,
        extras,
    )


def goals_frame(runs: dict[str, TestSetRun]) -> pd.DataFrame:
    """Returns the goals of every test set and method as one GOALS_SCHEMA table."""
    parts = []
    for test_set, run in runs.items():
        for key, per_scene in run.goals.items():
            for scene, poses in zip(run.scenes, per_scene):
                k, n = poses.shape[:2]
                parts.append(pd.DataFrame({
                    "test_set": test_set, "method": key, "scene_id": scene.id,
                    "sample": np.repeat(np.arange(k), n), "object_index": np.tile(np.arange(n), k),
                    "x": poses[:, :, 0].ravel(), "y": poses[:, :, 1].ravel(), "yaw": poses[:, :, 2].ravel(),
                }))
    return pd.concat(parts, ignore_index=True)


def goals_from_frame(df: pd.DataFrame, scenes: dict[str, Sequence[Scene]]) -> dict[str, dict[str, list[np.ndarray]]]:
    """Returns {test set: {method: per scene K x N x 3 poses}} of a GOALS_SCHEMA table, in `scenes` order.

    Raises MetricError naming the test set, method and scene whose goals are missing or of the
    wrong shape.
    """
    out: dict[str, dict[str, list[np.ndarray]]] = {}
    for (test_set, key), block in df.groupby(["test_set", "method"], sort=False):
        if test_set not in scenes:
            raise MetricError(f"goals of test set {test_set!r}, which is not among {sorted(scenes)}")
        # One sort of the block by (scene, sample, object), then a slice per scene: the rows of a
        # scene in (sample, object) order, as sorting each scene's rows on its own gives them.
        sid = block["scene_id"].to_numpy(dtype=object)
        sample = block["sample"].to_numpy()
        order = np.lexsort((block["object_index"].to_numpy(), sample, sid.astype(str)))
        sid, sample = sid[order], sample[order]
        xy = block[["x", "y", "yaw"]].to_numpy(np.float64)[order]
        starts = np.flatnonzero(np.r_[True, sid[1:] != sid[:-1]])
        ends = np.r_[starts[1:], len(sid)]
        by_scene = {sid[s]: (s, e) for s, e in zip(starts, ends)}
        arrays = []
        for scene in scenes[test_set]:
            span = by_scene.get(scene.id)
            if span is None:
                raise MetricError(f"{test_set}: method {key}: no goals for scene {scene.id}")
            s, e = span
            k = int(sample[s:e].max()) + 1
            if e - s != k * len(scene):
                raise MetricError(f"{test_set}: method {key}: scene {scene.id}: {e - s} goal rows, "
                                  f"expected {k} samples x {len(scene)} objects")
            arrays.append(xy[s:e].reshape(k, len(scene), 3))
        out.setdefault(test_set, {})[key] = arrays
    return out
