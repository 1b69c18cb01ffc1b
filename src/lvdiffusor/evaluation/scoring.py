"""Runs every method on the same test configurations and scores them: metrics.json's content."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from tqdm import tqdm

from lvdiffusor.domains import Domain
from lvdiffusor.evaluation.methods import GoalMethod, MethodResult
from lvdiffusor.evaluation.metrics import (
    KLConfig,
    MetricError,
    collision_rate,
    coverage_score,
    functional_accuracy,
    goal_scenes,
    marginal_kl,
    mean_goal_distance,
    out_of_workspace_rate,
    pair_name,
    relative_positions,
    summarise,
)
from lvdiffusor.scene import Scene


@dataclass
class Evaluation:
    """The scores of every method, and what the figures draw."""

    metrics: dict  # what metrics.json holds
    layouts: dict[str, list[list[Scene]]]  # method key -> per test scene, its K goal layouts
    coverage: dict[str, list[float]]  # method key -> CS_i per test scene
    test_scenes: list[Scene]


def check_goals(key: str, scenes: Sequence[Scene], result: MethodResult, num_samples: int) -> None:
    """Raises MetricError naming the method and scene whose goals are not K x N x 2 finite."""
    if len(result.goals) != len(scenes):
        raise MetricError(f"method {key}: goals for {len(result.goals)} scenes, expected {len(scenes)}")
    for scene, g in zip(scenes, result.goals):
        if g.shape != (num_samples, len(scene), 2):
            raise MetricError(f"method {key}: scene {scene.id}: goals of shape {g.shape}, expected ({num_samples}, {len(scene)}, 2)")
        if not np.isfinite(g).all():
            raise MetricError(f"method {key}: scene {scene.id}: goals are not finite")


def layout_scores(layouts: Sequence[Scene], domain: Domain) -> dict[str, float]:
    """Returns the functional accuracy, collision and out-of-workspace rates of layouts."""
    return {
        "functional_accuracy": functional_accuracy(layouts, domain),
        "collision_rate": collision_rate(layouts, domain),
        "out_of_workspace_rate": out_of_workspace_rate(layouts, domain),
    }


def kl_scores(test: Sequence[Scene], generated: Sequence[Scene], domain: Domain, cfg: KLConfig) -> dict[str, float | None]:
    """Returns {pair name: KL(test || generated)} for every pair of domain.kl_pairs."""
    return {
        pair_name(a, b): marginal_kl(relative_positions(test, a, b), relative_positions(generated, a, b), domain, cfg)
        for a, b in domain.kl_pairs
    }


def evaluate_methods(
    test_scenes: Sequence[Scene],
    methods: Sequence[GoalMethod],
    domain: Domain,
    num_samples: int,
    seed: int,
    kl_cfg: KLConfig,
) -> Evaluation:
    """Returns the scores of every method on the test scenes (K goals each, the same seed)."""
    if not test_scenes:
        raise MetricError(f"domain {domain.name}: no test scenes to evaluate on")
    test_scenes = list(test_scenes)
    per_method, layouts, coverage = {}, {}, {}
    for method in tqdm(methods, desc=f"evaluate {domain.name}", unit="method", disable=None):
        result = method.generate(test_scenes, num_samples, seed)
        check_goals(method.key, test_scenes, result, num_samples)
        method_layouts = [goal_scenes(s, g) for s, g in zip(test_scenes, result.goals)]
        flat = [layout for per_scene in method_layouts for layout in per_scene]
        scores = [coverage_score(s, g) for s, g in zip(test_scenes, result.goals)]
        per_method[method.key] = {
            "coverage": summarise(scores),
            "goal_distance": summarise([mean_goal_distance(s, g) for s, g in zip(test_scenes, result.goals)]),
            "kl": kl_scores(test_scenes, flat, domain, kl_cfg),
            **layout_scores(flat, domain),
            "time_per_goal_s": result.seconds / result.num_goals,
            **result.extras,
        }
        layouts[method.key] = method_layouts
        coverage[method.key] = scores
    metrics = {
        "domain": domain.name,
        "num_test_scenes": len(test_scenes),
        "num_samples": num_samples,
        "test_set": layout_scores(test_scenes, domain),
        "methods": per_method,
    }
    return Evaluation(metrics, layouts, coverage, test_scenes)
