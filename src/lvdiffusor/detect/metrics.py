"""Detection quality against what the renderer drew: precision and recall at an IoU
threshold, and category accuracy over the matched pairs, overall and on the truth objects that
overlap no other truth object (the detector's target is stated on those); per drawn category,
its recall, accuracy and what it was read as instead; and the yaw error of the matched pairs of
the right category, per category, modulo its symmetry.

Matching is category-agnostic and one-to-one: the assignment that maximises the summed IoU
(scipy.optimize.linear_sum_assignment) over the pairs whose IoU reaches the threshold. Each
figure takes the scenes' matches (match_scenes) where they are already made, so a report of all
of them matches every scene once.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, fields
from typing import Mapping, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from lvdiffusor.detect.nms import iou_matrix
from lvdiffusor.geometry import angular_distance
from lvdiffusor.scene import SceneObject, pairwise_overlap


def boxes_of(objects: Sequence[SceneObject]) -> np.ndarray:
    """Returns the (N, 4) array of (x0, y0, x1, y1) boxes in metres."""
    return np.array([o.bounds() for o in objects], dtype=np.float64).reshape(-1, 4)


def match(
    truth: Sequence[SceneObject], detected: Sequence[SceneObject], iou_threshold: float = 0.5
) -> list[tuple[int, int, float]]:
    """Returns the matched (truth index, detection index, IoU) pairs, in truth order."""
    if not truth or not detected:
        return []
    iou = iou_matrix(boxes_of(truth), boxes_of(detected))
    eligible = np.where(iou >= iou_threshold, iou, 0.0)
    rows, cols = linear_sum_assignment(eligible, maximize=True)
    pairs = [(int(r), int(c), float(iou[r, c])) for r, c in zip(rows, cols) if iou[r, c] >= iou_threshold]
    return sorted(pairs)


Matches = list[tuple[int, int, float]]


def match_scenes(truths: Sequence[Sequence[SceneObject]], detections: Sequence[Sequence[SceneObject]],
                 iou_threshold: float = 0.5) -> list[Matches]:
    """Returns match(truth, detected) of each scene given as parallel lists."""
    if len(truths) != len(detections):
        raise ValueError(f"{len(truths)} truth scenes but {len(detections)} detected scenes")
    return [match(t, d, iou_threshold) for t, d in zip(truths, detections)]


def isolated(truth: Sequence[SceneObject], min_area: float = 1e-6) -> np.ndarray:
    """Returns a boolean mask of the truth objects whose box overlaps no other truth box."""
    if not truth:
        return np.zeros(0, dtype=bool)
    xy = np.array([[o.x, o.y] for o in truth], dtype=np.float64)
    wh = np.array([[o.width, o.height] for o in truth], dtype=np.float64)
    yaws = np.array([o.yaw for o in truth], dtype=np.float64)
    return ~(pairwise_overlap(xy, wh, yaws) > min_area).any(axis=1)


@dataclass
class DetectionCounts:
    """Counts summed over scenes, from which every rate is derived."""

    truth: int = 0
    detected: int = 0
    matched: int = 0
    correct: int = 0
    truth_isolated: int = 0
    matched_isolated: int = 0
    correct_isolated: int = 0

    def add(self, other: "DetectionCounts") -> "DetectionCounts":
        for f in fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))
        return self

    def summary(self) -> dict[str, float | int]:
        """Returns the rates (NaN-free: a rate with no denominator is 0) and the counts."""

        def rate(n: int, d: int) -> float:
            return n / d if d else 0.0

        return {
            "precision": rate(self.matched, self.detected),
            "recall": rate(self.matched, self.truth),
            "category_accuracy": rate(self.correct, self.matched),
            "recall_isolated": rate(self.matched_isolated, self.truth_isolated),
            "category_accuracy_isolated": rate(self.correct_isolated, self.matched_isolated),
            **{f.name: getattr(self, f.name) for f in fields(self)},
        }


def score_scene(
    truth: Sequence[SceneObject], detected: Sequence[SceneObject], iou_threshold: float = 0.5,
    pairs: Matches | None = None,
) -> DetectionCounts:
    """Returns the counts of one scene (`pairs`: its match, when made)."""
    alone = isolated(truth)
    pairs = match(truth, detected, iou_threshold) if pairs is None else pairs
    counts = DetectionCounts(truth=len(truth), detected=len(detected), truth_isolated=int(alone.sum()))
    for t, d, _ in pairs:
        right = truth[t].category == detected[d].category
        counts.matched += 1
        counts.correct += int(right)
        if alone[t]:
            counts.matched_isolated += 1
            counts.correct_isolated += int(right)
    return counts


def score_scenes(
    truths: Sequence[Sequence[SceneObject]],
    detections: Sequence[Sequence[SceneObject]],
    iou_threshold: float = 0.5,
    matches: Sequence[Matches] | None = None,
) -> DetectionCounts:
    """Returns the counts summed over scenes given as parallel lists (`matches`: match_scenes')."""
    matches = match_scenes(truths, detections, iou_threshold) if matches is None else matches
    total = DetectionCounts()
    for t, d, pairs in zip(truths, detections, matches, strict=True):
        total.add(score_scene(t, d, pairs=pairs))
    return total


def per_category(truths: Sequence[Sequence[SceneObject]], detections: Sequence[Sequence[SceneObject]],
                 categories: Sequence[str], iou_threshold: float = 0.5,
                 matches: Sequence[Matches] | None = None) -> dict[str, dict]:
    """Returns, per drawn category (in `categories`' order, those drawn at least once): how many
    objects were drawn, matched (as in the totals: one to one, category-blind), matched with the
    right category, and read as each other category, with the recall and the category accuracy.
    The totals hide where a category is lost (a cup on its saucer read as one bowl)."""
    matches = match_scenes(truths, detections, iou_threshold) if matches is None else matches
    drawn: Counter[str] = Counter()
    read: dict[str, Counter[str]] = {}  # per drawn category, what its matched objects were read as
    for truth, found, pairs in zip(truths, detections, matches, strict=True):
        drawn.update(o.category for o in truth)
        for t, d, _ in pairs:
            read.setdefault(truth[t].category, Counter())[found[d].category] += 1
    out = {}
    for c in [c for c in categories if c in drawn]:
        as_read = read.get(c, Counter())
        m, right = sum(as_read.values()), as_read[c]
        out[c] = {"drawn": drawn[c], "matched": m, "correct": right, "recall": m / drawn[c],
                  "category_accuracy": right / m if m else 0.0,
                  "read_as": {k: n for k, n in sorted(as_read.items(), key=lambda kv: (-kv[1], kv[0])) if k != c}}
    return out


def yaw_errors(truths: Sequence[Sequence[SceneObject]], detections: Sequence[Sequence[SceneObject]],
               symmetry: Mapping[str, str], iou_threshold: float = 0.5,
               matches: Sequence[Matches] | None = None) -> dict[str, list[float]]:
    """Returns {category: yaw errors in degrees} of the matched pairs whose category is right,
    each the angular distance modulo the category's symmetry (0 for a round one)."""
    matches = match_scenes(truths, detections, iou_threshold) if matches is None else matches
    out: dict[str, list[float]] = {}
    for truth, found, pairs in zip(truths, detections, matches, strict=True):
        for t, d, _ in pairs:
            c = truth[t].category
            if found[d].category == c:
                out.setdefault(c, []).append(float(np.degrees(angular_distance(found[d].yaw, truth[t].yaw, symmetry[c]))))
    return out


def yaw_summary(errors: Mapping[str, Sequence[float]], within_deg: float = 5.0) -> dict[str, dict[str, float | int]]:
    """Returns {category: {objects, median_deg, within_5deg}} of yaw_errors, categories in order."""
    return {c: {"objects": len(e), "median_deg": float(np.median(e)),
                f"within_{within_deg:g}deg": float(np.mean(np.asarray(e) <= within_deg))}
            for c, e in errors.items() if len(e)}
