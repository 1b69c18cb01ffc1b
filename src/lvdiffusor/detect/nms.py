"""Non-maximum suppression of pixel boxes: per class, then across classes."""

from __future__ import annotations

from typing import Sequence

import numpy as np


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Returns the len(a) x len(b) IoU matrix of (x0, y0, x1, y1) boxes (vectorised)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    w = np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0])
    h = np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1])
    inter = np.clip(w, 0, None) * np.clip(h, 0, None)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)


def nms(boxes: np.ndarray, scores: np.ndarray, iou_threshold: float) -> np.ndarray:
    """Returns the indices of the boxes kept by greedy NMS, best score first.

    A box is dropped when its IoU with a better-scoring kept box exceeds `iou_threshold`.
    """
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    if len(boxes) != len(scores):
        raise ValueError(f"{len(boxes)} boxes but {len(scores)} scores")
    order = np.argsort(-scores, kind="stable")
    iou = iou_matrix(boxes, boxes)
    suppressed = np.zeros(len(boxes), dtype=bool)
    keep = []
    for i in order:  # loops over detections (tens), never over pixels
        if suppressed[i]:
            continue
        keep.append(i)
        suppressed |= iou[i] > iou_threshold
    return np.asarray(keep, dtype=np.int64)


def class_nms(
    boxes: np.ndarray,
    scores: np.ndarray,
    labels: Sequence[str],
    iou_threshold: float,
    cross_class_iou: float | None = None,
) -> np.ndarray:
    """Returns the indices kept by NMS within each label, then across labels.

    The second pass (at `cross_class_iou`, default the same threshold) removes one box that
    the model reported twice under two names, keeping the better-scoring name.
    """
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    labels = list(labels)
    kept: list[int] = []
    for label in dict.fromkeys(labels):
        idx = np.array([i for i, lab in enumerate(labels) if lab == label], dtype=np.int64)
        kept.extend(idx[nms(boxes[idx], scores[idx], iou_threshold)].tolist())
    kept_arr = np.asarray(kept, dtype=np.int64)
    if len(kept_arr) == 0:
        return kept_arr
    cross = iou_threshold if cross_class_iou is None else cross_class_iou
    second = kept_arr[nms(boxes[kept_arr], scores[kept_arr], cross)]
    return second[np.argsort(-scores[second], kind="stable")]
