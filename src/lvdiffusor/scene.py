"""The scene model every part shares (DESIGN.md section 3).

Table frame: metres, origin at the centre of the workspace, +x to the user's right,
+y away from the user. A pose is the centre (x, y) of an object's box and its yaw (radians,
counter-clockwise, the angle of its width axis from +x; DESIGN.md section 5); its size is its own
extents (width along its width axis, height across it). A yaw of 0, the default of an object
read without one, is the axis-aligned box of width along x and height along y. The oriented
geometry is lvdiffusor.geometry's; at yaw 0 these functions give the axis-aligned numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from lvdiffusor import geometry


@dataclass(frozen=True)
class Workspace:
    """An axis-aligned rectangle of the given size, centred on the origin."""

    width: float
    height: float

    @property
    def half_extent(self) -> np.ndarray:
        return np.array([self.width / 2.0, self.height / 2.0])

    def contains(self, obj: "SceneObject", tol: float = 1e-6) -> bool:
        """Returns whether the object's whole box (turned by its yaw) lies inside the workspace."""
        if obj.yaw != 0.0:
            return bool(geometry.inside([[obj.x, obj.y]], [[obj.width, obj.height]], obj.yaw, self.half_extent, tol)[0])
        hx, hy = self.width / 2.0, self.height / 2.0
        return (
            obj.x - obj.width / 2.0 >= -hx - tol
            and obj.x + obj.width / 2.0 <= hx + tol
            and obj.y - obj.height / 2.0 >= -hy - tol
            and obj.y + obj.height / 2.0 <= hy + tol
        )

    def clip_centres(self, xy: np.ndarray, sizes: np.ndarray) -> np.ndarray:
        """Returns centres moved the least so that every box (N x 2 sizes) lies inside."""
        limit = np.maximum(self.half_extent - np.asarray(sizes) / 2.0, 0.0)
        return np.clip(xy, -limit, limit)


@dataclass(frozen=True)
class SceneObject:
    """One object: its category, its own extents, (optionally) its centre, and its yaw (0 when
    not given: the axis-aligned box)."""

    category: str
    width: float
    height: float
    x: float = math.nan
    y: float = math.nan
    confidence: float = 1.0
    yaw: float = 0.0

    @property
    def has_pose(self) -> bool:
        return math.isfinite(self.x) and math.isfinite(self.y)

    def moved(self, x: float, y: float) -> "SceneObject":
        return replace(self, x=float(x), y=float(y))

    def turned(self, yaw: float) -> "SceneObject":
        return replace(self, yaw=float(yaw))

    def bounds(self) -> tuple[float, float, float, float]:
        """Returns (x0, y0, x1, y1) of the box, or of the axis-aligned box around it when turned."""
        if self.yaw != 0.0:
            hx, hy = geometry.aabb_half_extents([[self.width, self.height]], self.yaw)[0]
            return (self.x - hx, self.y - hy, self.x + hx, self.y + hy)
        return (
            self.x - self.width / 2.0,
            self.y - self.height / 2.0,
            self.x + self.width / 2.0,
            self.y + self.height / 2.0,
        )


@dataclass
class Scene:
    """A scene: an id and its objects, in order, with free-form provenance."""

    id: str
    objects: list[SceneObject]
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.objects)

    @property
    def categories(self) -> list[str]:
        return [o.category for o in self.objects]

    def positions(self) -> np.ndarray:
        return np.array([[o.x, o.y] for o in self.objects], dtype=np.float64).reshape(-1, 2)

    def sizes(self) -> np.ndarray:
        return np.array([[o.width, o.height] for o in self.objects], dtype=np.float64).reshape(-1, 2)

    def yaws(self) -> np.ndarray:
        return np.array([o.yaw for o in self.objects], dtype=np.float64)

    def footprints(self) -> np.ndarray:
        """Returns the (width, height) of the axis-aligned box around each object as turned: its
        own extents at yaw 0 or a half turn (to the bit), larger in between."""
        sizes = self.sizes()
        yaws = self.yaws()
        if not np.any(yaws != 0.0):
            return sizes
        return geometry.footprints(sizes, yaws)

    def with_positions(self, xy: np.ndarray) -> "Scene":
        objs = [o.moved(p[0], p[1]) for o, p in zip(self.objects, np.asarray(xy))]
        return Scene(self.id, objs, dict(self.meta))

    def with_poses(self, poses: np.ndarray) -> "Scene":
        """Returns the scene with each object moved and turned to its row (x, y, yaw) of `poses`."""
        objs = [o.moved(float(p[0]), float(p[1])).turned(float(p[2])) for o, p in zip(self.objects, np.asarray(poses))]
        return Scene(self.id, objs, dict(self.meta))

    def of_category(self, category: str) -> list[int]:
        return [i for i, o in enumerate(self.objects) if o.category == category]


def overlap_area(a: SceneObject, b: SceneObject) -> float:
    """Returns the area (m^2) shared by the boxes of a and b (exact for turned boxes)."""
    if a.yaw != 0.0 or b.yaw != 0.0:
        return float(geometry.overlap_area([[a.x, a.y]], [[a.width, a.height]], a.yaw,
                                           [[b.x, b.y]], [[b.width, b.height]], b.yaw)[0])
    ax0, ay0, ax1, ay1 = a.bounds()
    bx0, by0, bx1, by1 = b.bounds()
    w = min(ax1, bx1) - max(ax0, bx0)
    h = min(ay1, by1) - max(ay0, by0)
    return max(w, 0.0) * max(h, 0.0)


def box_iou(a: Sequence[float], b: Sequence[float]) -> float:
    """Returns the IoU of two (x0, y0, x1, y1) boxes."""
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    inter = max(w, 0.0) * max(h, 0.0)
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def overlapping_pairs(
    objects: Sequence[SceneObject],
    allowed: dict[str, str] | None = None,
    min_area: float = 1e-5,
) -> list[tuple[int, int]]:
    """Returns the index pairs whose boxes overlap by more than `min_area` m^2.

    `allowed` maps a category to the one it may stand on (a cup on its saucer); such pairs
    are intended stacking, not collisions.
    """
    allowed = allowed or {}
    cats = [o.category for o in objects]
    ii, jj = [], []
    for i in range(len(objects)):
        for j in range(i + 1, len(objects)):
            if allowed.get(cats[i]) != cats[j] and allowed.get(cats[j]) != cats[i]:
                ii.append(i)
                jj.append(j)
    if not ii:
        return []
    area = _pair_overlap_areas(objects, np.array(ii), np.array(jj))
    return [(i, j) for i, j, s in zip(ii, jj, area.tolist()) if s > min_area]


def _pair_overlap_areas(objects: Sequence[SceneObject], ii: np.ndarray, jj: np.ndarray) -> np.ndarray:
    """Returns overlap_area(objects[i], objects[j]) of each pair, to the bit, for all pairs at once
    (one call of geometry.overlap_area: shapely's intersections of all the turned pairs together)."""
    xy = np.array([(o.x, o.y) for o in objects], dtype=np.float64)
    size = np.array([(o.width, o.height) for o in objects], dtype=np.float64)
    yaw = np.array([o.yaw for o in objects], dtype=np.float64)
    return geometry.overlap_area(xy[ii], size[ii], yaw[ii], xy[jj], size[jj], yaw[jj])


def pairwise_overlap(xy: np.ndarray, sizes: np.ndarray, yaws: np.ndarray | None = None) -> np.ndarray:
    """Returns the N x N matrix of overlap areas of boxes (vectorised, diagonal zero); exact for
    turned boxes when `yaws` holds a yaw that is not 0."""
    if yaws is not None and np.any(np.asarray(yaws) != 0.0):
        n = len(xy)
        i, j = np.triu_indices(n, k=1)
        area = np.zeros((n, n))
        yaws = np.asarray(yaws)
        area[i, j] = area[j, i] = geometry.overlap_area(xy[i], sizes[i], yaws[i], xy[j], sizes[j], yaws[j])
        return area
    lo = xy - sizes / 2.0
    hi = xy + sizes / 2.0
    w = np.minimum(hi[:, None, 0], hi[None, :, 0]) - np.maximum(lo[:, None, 0], lo[None, :, 0])
    h = np.minimum(hi[:, None, 1], hi[None, :, 1]) - np.maximum(lo[:, None, 1], lo[None, :, 1])
    area = np.clip(w, 0, None) * np.clip(h, 0, None)
    np.fill_diagonal(area, 0.0)
    return area


@dataclass(frozen=True)
class PixelFrame:
    """The map between a top-down image that covers exactly the workspace and the table frame.

    Pixel (u, v) has u to the right and v down; the table frame has +y up in the image.
    """

    workspace: Workspace
    pixels_per_metre: float

    @classmethod
    def for_image(cls, workspace: Workspace, image_width_px: int) -> "PixelFrame":
        return cls(workspace, image_width_px / workspace.width)

    @property
    def size_px(self) -> tuple[int, int]:
        """Returns (width, height) of the image in pixels."""
        return (
            int(round(self.workspace.width * self.pixels_per_metre)),
            int(round(self.workspace.height * self.pixels_per_metre)),
        )

    def to_pixels(self, x: float, y: float) -> tuple[float, float]:
        """Returns (u, v) of the table point (x, y)."""
        s = self.pixels_per_metre
        return ((x + self.workspace.width / 2.0) * s, (self.workspace.height / 2.0 - y) * s)

    def to_metres(self, u: float, v: float) -> tuple[float, float]:
        """Returns the table point (x, y) of pixel coordinates (u, v)."""
        s = self.pixels_per_metre
        return (u / s - self.workspace.width / 2.0, self.workspace.height / 2.0 - v / s)

    def box_to_object(self, category: str, u0: float, v0: float, u1: float, v1: float, confidence: float = 1.0) -> SceneObject:
        """Returns the object of a pixel box (u0, v0) to (u1, v1), exclusive upper corner."""
        x0, y1 = self.to_metres(u0, v0)
        x1, y0 = self.to_metres(u1, v1)
        return SceneObject(category, x1 - x0, y1 - y0, (x0 + x1) / 2.0, (y0 + y1) / 2.0, confidence)

    def object_to_box(self, obj: SceneObject) -> tuple[float, float, float, float]:
        """Returns the pixel box (u0, v0, u1, v1) of an object."""
        u0, v0 = self.to_pixels(obj.x - obj.width / 2.0, obj.y + obj.height / 2.0)
        u1, v1 = self.to_pixels(obj.x + obj.width / 2.0, obj.y - obj.height / 2.0)
        return (u0, v0, u1, v1)


def free_spot(size: np.ndarray, xy: np.ndarray, sizes: np.ndarray, ws: Workspace, rng: np.random.Generator,
              tries: int = 24) -> np.ndarray:
    """Returns the centre, among random candidates inside the workspace, overlapping the least."""
    limit = np.maximum(ws.half_extent - size / 2, 0.0)
    cand = rng.uniform(-limit, limit, size=(tries, 2))
    if len(xy) == 0:
        return cand[0]
    lo = np.maximum(cand[:, None, :] - size / 2, xy[None] - sizes[None] / 2)
    hi = np.minimum(cand[:, None, :] + size / 2, xy[None] + sizes[None] / 2)
    area = np.clip(hi - lo, 0, None).prod(axis=2).sum(axis=1)
    return cand[int(np.argmin(area))]
