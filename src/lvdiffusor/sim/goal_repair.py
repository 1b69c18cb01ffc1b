"""Goal repair before execution: a sampled goal whose boxes overlap is moved the least so that
no two objects overlap and the domain's functional rules still hold.

The diffusion model's goals are samples: at the paper's data sizes some of them have two boxes
overlapping by a few centimetres (reports/domains/D/metrics.json: collision_rate). A robot told to put
a mouse where the keyboard stands knocks one of them over. Algorithm 1 assumes collision-free
goals, so `execute` repairs them with the same optimiser the rules reasoner uses
(lvdiffusor.placement: L-BFGS-B, close to the sampled positions), and reports how many goals
it changed and by how much. `sim.repair_goals: false` executes the raw samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lvdiffusor.domains import Domain
from lvdiffusor.functional import has_collision
from lvdiffusor.placement import place
from lvdiffusor.scene import Scene


@dataclass(frozen=True)
class Repair:
    goal: np.ndarray
    changed: bool
    displacement_m: float  # mean distance the objects moved (0 when unchanged)
    how: str


def repair_goal(domain: Domain, scene: Scene, goal: np.ndarray) -> Repair:
    """Returns the goal (N x 3 poses) itself when its boxes, as the goal turns them, do not overlap,
    else the nearest repaired goal: the centres moved apart, the yaws kept (the optimiser keeps
    the axis-aligned boxes around the turned ones apart)."""
    goal = np.asarray(goal, dtype=float)
    if goal.ndim != 2 or goal.shape[1] != 3:
        raise ValueError(f"scene {scene.id}: a goal to repair is N x 3 poses, got shape {goal.shape}")
    turned = scene.with_poses(goal)
    if not has_collision(turned, domain):
        return Repair(goal, False, 0.0, "collision-free")
    xy, how = place(domain, scene.categories, turned.footprints(), goal[:, :2])
    if xy is None:  # nothing fits: execute the sample as it is and let the episode count it
        return Repair(goal, False, 0.0, how)
    moved = float(np.linalg.norm(xy - goal[:, :2], axis=1).mean())
    return Repair(np.concatenate([xy, goal[:, 2:]], axis=1), True, moved, how)


def repair_goals(domain: Domain, scenes: list[Scene], goals: list[np.ndarray]) -> tuple[list[np.ndarray], dict]:
    """Returns the repaired goals and {goals, goals_repaired, mean_repair_m} for the metrics."""
    repairs = [repair_goal(domain, s, g) for s, g in zip(scenes, goals)]
    moved = [r.displacement_m for r in repairs if r.changed]
    return [r.goal for r in repairs], {
        "goals": len(repairs),
        "goals_repaired": len(moved),
        "mean_repair_m": float(np.mean(moved)) if moved else 0.0,
    }
