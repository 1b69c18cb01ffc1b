"""Measures of an executed rearrangement, per object and per scene, and their summary."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import asdict, dataclass, field
from typing import Sequence

import numpy as np


@dataclass
class ObjectOutcome:
    """The final state of one object against its goal."""

    category: str
    goal_x: float
    goal_y: float
    final_x: float
    final_y: float
    final_z: float  # centre height above the table top (m): shows what it stands on
    error: float  # final position error in the table plane (m)
    tilt_deg: float
    success: bool  # within the position and yaw tolerances, upright and on the table
    knocked_over: bool
    left_table: bool
    collisions: int  # contact onsets with other objects while it was handled
    moved_away: int  # times it was moved out of another's way
    reason: str | None  # why it failed, None on success
    symmetry: str  # the category's (lvdiffusor.geometry): yaw errors are modulo it
    goal_yaw: float
    final_yaw: float
    yaw_error_deg: float  # the final yaw's turn from the goal's, modulo the symmetry (0 when full)


@dataclass
class EpisodeResult:
    """One executed scene: per-object outcomes, the order used and its cost."""

    scene_id: str
    objects: list[ObjectOutcome]
    order: list[int]
    steps: int
    sim_time: float  # s
    wall_time: float  # s
    exploded: bool = False
    goal_overlaps: int = 0  # object pairs whose goal boxes overlap (other than stacking)
    frames: list = field(default_factory=list, repr=False)  # PIL images for a GIF
    before: object = field(default=None, repr=False)  # PIL image
    after: object = field(default=None, repr=False)

    @property
    def success_rate(self) -> float:
        return float(np.mean([o.success for o in self.objects])) if self.objects else 0.0

    @property
    def success(self) -> bool:
        return bool(self.objects) and all(o.success for o in self.objects)

    def final_xy(self) -> np.ndarray:
        return np.array([[o.final_x, o.final_y] for o in self.objects])

    def to_dict(self) -> dict:
        return {
            "id": self.scene_id,
            "success": self.success,
            "success_rate": self.success_rate,
            "order": list(self.order),
            "steps": self.steps,
            "sim_time_s": self.sim_time,
            "wall_time_s": self.wall_time,
            "exploded": self.exploded,
            "goal_overlaps": self.goal_overlaps,
            "objects": [_finite(asdict(o)) for o in self.objects],
        }


def _finite(d: dict) -> dict:
    """Returns d with non-finite floats as None (JSON has no NaN; an exploded episode has them)."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def failure_reason(outcome_reason: str | None, success: bool, knocked: bool, left: bool,
                   turned: bool = True) -> str | None:
    """Returns why an object failed: the first recorded failure, else what the measure shows
    (`turned`: its yaw is within the tolerance; off_yaw when only that fails)."""
    if success:
        return None
    if outcome_reason:
        return outcome_reason
    if left:
        return "left_table"
    if knocked:
        return "knocked_over"
    return "off_target" if turned else "off_yaw"


def summarize(results: Sequence[EpisodeResult], rejected: dict[str, str] | None = None) -> dict:
    """Returns the scene-set metrics that execution.json holds (DVC metrics)."""
    objs = [o for r in results for o in r.objects]
    oriented = [o.yaw_error_deg for o in objs if o.symmetry != "full"]
    wall = [r.wall_time for r in results]
    reasons = Counter(o.reason for o in objs if o.reason)
    return {
        "scenes": len(results),
        "objects": len(objs),
        "success_rate": float(np.mean([o.success for o in objs])) if objs else 0.0,
        "scene_success_rate": float(np.mean([r.success for r in results])) if results else 0.0,
        "median_error_m": float(np.median([o.error for o in objs])) if objs else 0.0,
        # The yaw of the objects whose symmetry is not full (a plate has none to miss).
        "oriented_objects": len(oriented),
        "median_yaw_error_deg": float(np.median(oriented)) if oriented else 0.0,
        "max_yaw_error_deg": float(np.max(oriented)) if oriented else 0.0,
        "knocked_over": int(sum(o.knocked_over for o in objs)),
        "left_table": int(sum(o.left_table for o in objs)),
        "collisions": int(sum(o.collisions for o in objs)),
        "moved_away": int(sum(o.moved_away for o in objs)),
        "exploded": int(sum(r.exploded for r in results)),
        "goal_overlaps": int(sum(r.goal_overlaps for r in results)),
        "failures": dict(sorted(reasons.items())),
        "rejected_scenes": len(rejected or {}),
        "sim_time_s": float(sum(r.sim_time for r in results)),
        "steps": int(sum(r.steps for r in results)),
        "wall_time_s": float(sum(wall)),
        "median_episode_wall_s": float(np.median(wall)) if wall else 0.0,
        "episodes_per_minute": float(60.0 / np.median(wall)) if wall and np.median(wall) > 0 else 0.0,
        "per_scene": {r.scene_id: {"success_rate": r.success_rate, "success": r.success} for r in results},
    }
