"""Scores of goals as poses (orientation part 2): position and yaw together.

- SE(2) matching distance: the sum over objects of ||p_gt - p_gen||^2 + LAMBDA d(yaw_gt, yaw_gen)^2,
  d the turn between the two yaws modulo the category's symmetry (lvdiffusor.geometry
  .angular_distance: 0 for a round object, at most pi/2 for a knife, pi for a mug); objects of one
  category are matched by the Hungarian algorithm on that summed cost, as the position-only
  matching (metrics.matching_distances) matches them on position. The SE(2) coverage score is its
  minimum over the K goals. Position-only coverage stays the paper's score and the headline; this
  one is reported beside it.
- LAMBDA = (0.02 m / 10 degrees)^2, in m^2 per rad^2: execution counts an object placed within 2 cm
  and 10 degrees of its goal, so an object at the edge of that tolerance in position costs what an
  object at its edge in yaw costs.
- Orientation accuracy: for each test layout, the goal closest to it in SE(2); for each of its
  objects whose symmetry is not full, the yaw error to its matched object. orientation_summary
  gives the median and the share within 10 degrees per category.
- Relative yaw of a pair (the marginal divergences' yaw term): the turn of `other` against
  `anchor` in every layout holding both, as metrics.relative_positions takes offsets, on the
  circle of the pair's period (the shorter of the two symmetries' periods: a knife's yaw is known
  only up to a half turn, so its turn against a cup is too; none when either is round), and
  KL(test || generated) and JS of their wrapped-normal densities on that circle.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from lvdiffusor.domains import Domain
from lvdiffusor.evaluation.metrics import MetricError, js_divergence, kl_divergence, pair_instances
from lvdiffusor.geometry import PERIOD, angular_distance, fold_yaw
from lvdiffusor.scene import Scene

LAMBDA = (0.02 / math.radians(10.0)) ** 2  # m^2 / rad^2: 2 cm weighs what 10 degrees weighs
WITHIN_DEG = 10.0  # the orientation accuracy's share: within execution's yaw tolerance (sim.success_yaw_tolerance_deg)


def _checked(gt: Scene, xy, yaw) -> tuple[np.ndarray, np.ndarray]:
    xy = np.asarray(xy, dtype=np.float64)
    yaw = np.asarray(yaw, dtype=np.float64)
    n = len(gt)
    if xy.ndim != 3 or xy.shape[0] == 0 or xy.shape[1:] != (n, 2):
        raise MetricError(f"scene {gt.id}: expected K x {n} x 2 goal positions, got {xy.shape}")
    if yaw.shape != xy.shape[:2]:
        raise MetricError(f"scene {gt.id}: expected {xy.shape[0]} x {n} goal yaws, got {yaw.shape}")
    if not (np.isfinite(xy).all() and np.isfinite(yaw).all()):
        raise MetricError(f"scene {gt.id}: goals hold a non-finite position or yaw")
    return xy, yaw


def _category_costs(gt: Scene, xy: np.ndarray, yaw: np.ndarray, idx: list[int], symmetry: str,
                    lam: float) -> np.ndarray:
    """Returns the (K, m, m) costs of matching the category's m test objects (rows) to its m
    generated ones (columns), goal by goal."""
    truth_xy, truth_yaw = gt.positions()[idx], gt.yaws()[idx]
    d2 = np.sum((truth_xy[None, :, None, :] - xy[:, None, idx, :]) ** 2, axis=-1)
    turn = angular_distance(truth_yaw[None, :, None], yaw[:, None, idx], symmetry)
    return d2 + lam * turn**2


def pose_matching(gt: Scene, xy, yaw, domain: Domain, lam: float = LAMBDA
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Returns the (K,) SE(2) matching distances of K goals (xy K x N x 2, yaw K x N, in the order
    of gt.objects) to `gt`, and the (K, N) index of the generated object matched to each test
    object."""
    xy, yaw = _checked(gt, xy, yaw)
    k = len(xy)
    totals = np.zeros(k)
    matched = np.tile(np.arange(len(gt)), (k, 1))
    for category in dict.fromkeys(gt.categories):
        idx = gt.of_category(category)
        cost = _category_costs(gt, xy, yaw, idx, domain.symmetry(category), lam)
        if len(idx) == 1:
            totals += cost[:, 0, 0]
            continue
        for g in range(k):
            rows, cols = linear_sum_assignment(cost[g])
            totals[g] += float(cost[g][rows, cols].sum())
            matched[g, np.asarray(idx)[rows]] = np.asarray(idx)[cols]
    return totals, matched


def se2_coverage_score(gt: Scene, xy, yaw, domain: Domain, lam: float = LAMBDA) -> float:
    """Returns the minimum over the K goals of the SE(2) matching distance to `gt` (m^2)."""
    return float(pose_matching(gt, xy, yaw, domain, lam)[0].min())


def closest_goal_yaw_errors(gt: Scene, xy, yaw, domain: Domain, lam: float = LAMBDA) -> dict[str, list[float]]:
    """Returns {category: [yaw error, radians]} of the goal closest to `gt` in SE(2), one error per
    test object whose symmetry is not full, against the generated object matched to it."""
    totals, matched = pose_matching(gt, xy, yaw, domain, lam)
    best = int(np.argmin(totals))
    goal_yaw = np.asarray(yaw, dtype=np.float64)[best]
    errors: dict[str, list[float]] = {}
    for i, obj in enumerate(gt.objects):
        symmetry = domain.symmetry(obj.category)
        if symmetry == "full":
            continue
        err = float(angular_distance(obj.yaw, goal_yaw[matched[best, i]], symmetry))
        errors.setdefault(obj.category, []).append(err)
    return errors


def merge_errors(parts: Sequence[Mapping[str, Sequence[float]]]) -> dict[str, list[float]]:
    """Returns the per-category errors of many layouts, joined."""
    out: dict[str, list[float]] = {}
    for part in parts:
        for category, errs in part.items():
            out.setdefault(category, []).extend(float(e) for e in errs)
    return out


def orientation_summary(errors: Mapping[str, Sequence[float]], within_deg: float = WITHIN_DEG
                        ) -> dict[str, dict[str, float | int]]:
    """Returns, per category with an error, its objects, median yaw error in degrees, and the share
    within `within_deg` degrees."""
    out: dict[str, dict[str, float | int]] = {}
    for category in sorted(errors):
        deg = np.degrees(np.asarray(errors[category], dtype=np.float64))
        if deg.size == 0:
            continue
        out[category] = {
            "objects": int(deg.size),
            "median_deg": float(np.median(deg)),
            f"within_{within_deg:g}deg": float(np.mean(deg <= within_deg)),
        }
    return out


def pair_period(domain: Domain, anchor: str, other: str) -> float | None:
    """Returns the period (radians) of other's turn against anchor, or None when either is round."""
    a, b = domain.symmetry(anchor), domain.symmetry(other)
    if a == "full" or b == "full":
        return None
    return min(PERIOD[a], PERIOD[b])


def relative_yaws(layouts: Sequence[Scene], anchor: str, other: str, domain: Domain) -> np.ndarray:
    """Returns the turns yaw_other - yaw_anchor (radians, in [-period/2, period/2)) over every
    layout holding both categories: each instance of `other` against the first `anchor`, as
    metrics.relative_positions; empty when the pair has no period (pair_period)."""
    period = pair_period(domain, anchor, other)
    if period is None:
        return np.zeros(0)
    symmetry = "pi" if period == math.pi else "none"
    rows = [o.yaw - a.yaw for a, o in pair_instances(layouts, anchor, other)]
    return fold_yaw(np.asarray(rows, dtype=np.float64), symmetry)


def circular_density(turns: np.ndarray, period: float, bins: int, std: float) -> np.ndarray:
    """Returns the wrapped-normal kernel density (std radians) of turns on `bins` cells of the
    circle of `period`, as probabilities (sums to 1)."""
    if len(turns) < 3:
        raise MetricError(f"a circular density needs at least 3 turns, got {len(turns)}")
    centres = (np.arange(bins) + 0.5) * period / bins - period / 2.0
    d = centres[:, None] - np.asarray(turns, dtype=np.float64)[None, :]
    d = (d + period / 2.0) % period - period / 2.0  # the shortest way round
    # the kernel wrapped once each way: std is a few degrees against a period of 180 or 360
    density = sum(np.exp(-0.5 * ((d + w * period) / std) ** 2) for w in (-1, 0, 1)).sum(axis=1)
    return density / density.sum()


def relative_yaw_divergences(test: np.ndarray, generated: np.ndarray, period: float, bins: int, std: float,
                             floor: float) -> dict[str, float | None]:
    """Returns {'kl': KL(test || generated), 'js': JS} of two sets of relative turns on the circle
    of `period` (`floor`: probability added to every cell of both before renormalising, as the
    position term's), or None for each when a set has fewer than 3 turns."""
    if len(test) < 3 or len(generated) < 3:
        return {"kl": None, "js": None}
    p = circular_density(test, period, bins, std) + floor
    q = circular_density(generated, period, bins, std) + floor
    p, q = p / p.sum(), q / q.sum()
    return {"kl": kl_divergence(p, q), "js": js_divergence(p, q)}
