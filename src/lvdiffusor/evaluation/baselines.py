"""The paper's baselines: Rand-No-Coll and a DALL-E-Bot-style zero-shot VLM pipeline.

Rand-No-Coll (the paper's lower bound, after DALL-E-Bot): every object at a uniformly random
yaw (folded by its symmetry: a plate's is 0) and a uniformly random centre that keeps its turned
box inside the workspace, redrawn until it overlaps nothing placed before.

DALL-E-Bot-style (Kapelyukh et al., as the paper runs it): the same VLM backend is prompted for
the test objects; the image is detected; it passes the filter when every requested object is
present, no category appears more often than requested, and no two of the requested boxes
overlap (intended stacking, a cup on its saucer, is allowed); detections are matched to the test
objects by the Hungarian algorithm on category and size, and their poses (centre and the
detector's yaw) are the goal. At most
`max_attempts` images are tried per goal. When all fail, the failure is counted and the goal
scored for that sample is a Rand-No-Coll layout, so a failure costs coverage as it would cost a
robot a tidy table.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Callable, Protocol, Sequence

import numpy as np
from PIL import Image
from scipy.optimize import linear_sum_assignment

from lvdiffusor.domains import Domain
from lvdiffusor.errors import LvdError
from lvdiffusor.geometry import fold_yaw, footprints, overlaps
from lvdiffusor.scene import Scene, SceneObject, overlapping_pairs


class BaselineError(LvdError, ValueError):
    """A baseline cannot produce a goal for a test scene."""


class RandNoColl:
    """Random collision-free placement inside the workspace, with bounded tries."""

    def __init__(self, domain: Domain, max_tries: int = 200, max_restarts: int = 100):
        self.domain = domain
        self.max_tries = max_tries
        self.max_restarts = max_restarts

    def layout(self, scene: Scene, rng: np.random.Generator) -> np.ndarray:
        """Returns N x 3 poses (x, y, yaw): every turned box inside the workspace (its footprint, the
        axis-aligned box around it as turned, inside), no two turned boxes overlapping (separating
        axes, lvdiffusor.geometry.overlaps). The yaws are drawn anew at each restart."""
        own = scene.sizes()
        limit = self.domain.ws.half_extent - own / 2.0
        if (limit < 0).any():
            i = int(np.argwhere(limit < 0)[0, 0])
            raise BaselineError(f"scene {scene.id}: object {i} ({scene.objects[i].category}) is larger than the workspace")
        symmetry = [self.domain.symmetry(o.category) for o in scene.objects]
        # Largest first: small objects fit in the gaps big ones leave, not the other way round.
        order = np.argsort(-own.prod(axis=1), kind="stable")
        for _ in range(self.max_restarts):
            yaw = np.array([fold_yaw(t, s) for t, s in zip(rng.uniform(-math.pi, math.pi, len(own)), symmetry)])
            sizes = footprints(own, yaw)
            reach = self.domain.ws.half_extent - sizes / 2.0
            if (reach < 0).any():
                continue  # a turn whose footprint does not fit: draw the yaws again
            xy = self._try_layout(own, yaw, reach, order, rng)
            if xy is not None:
                return np.concatenate([xy, yaw[:, None]], axis=1)
        raise BaselineError(
            f"scene {scene.id}: no collision-free random layout in {self.max_restarts} restarts "
            f"of {self.max_tries} tries per object"
        )

    def _try_layout(self, sizes, yaw, limit, order, rng) -> np.ndarray | None:
        """Returns N x 2 centres of the boxes (own sizes, turned by yaw) placed in `order`, each at
        the first of max_tries uniform candidates within `limit` that overlaps nothing placed; None
        when an object finds none."""
        xy = np.zeros_like(sizes)
        placed: list[int] = []
        for i in order:
            candidates = rng.uniform(-limit[i], limit[i], size=(self.max_tries, 2))
            if placed:
                t, p = len(candidates), len(placed)
                hit = overlaps(np.repeat(candidates, p, axis=0), np.broadcast_to(sizes[i], (t * p, 2)),
                               np.full(t * p, yaw[i]), np.tile(xy[placed], (t, 1)), np.tile(sizes[placed], (t, 1)),
                               np.tile(yaw[placed], t)).reshape(t, p).any(axis=1)
                if hit.all():
                    return None
                c = candidates[int(np.argmin(hit))]
            else:
                c = candidates[0]
            xy[i] = c
            placed.append(int(i))
        return xy

    def goals(self, scene: Scene, num_samples: int, rng: np.random.Generator) -> np.ndarray:
        """Returns K x N x 3 independent random layouts (poses)."""
        return np.stack([self.layout(scene, rng) for _ in range(num_samples)])


class ImageGenerator(Protocol):
    def generate(self, prompts: list[str], seeds: list[int]) -> list: ...


class Detector(Protocol):
    def detect(self, image: Image.Image) -> list[SceneObject]: ...


def filter_detections(scene: Scene, detections: Sequence[SceneObject], domain: Domain) -> str | None:
    """Returns None when the detections pass DALL-E-Bot's filter, else why they fail.

    Requested categories must be detected exactly as often as requested (present, and no
    duplicate beyond the count); categories nobody asked for are ignored, as they are not part of
    the goal; the kept boxes must not overlap, except for the domain's stacking pairs. A box
    without a finite centre or a positive size rejects the image (reason "malformed").
    """
    for d in detections:
        if not (d.width > 0 and d.height > 0 and d.has_pose):
            return f"malformed {d.category} box"
    requested = Counter(scene.categories)
    found = Counter(d.category for d in detections)
    for category, count in requested.items():
        if found[category] < count:
            return f"missing {category}"
        if found[category] > count:
            return f"duplicate {category}"
    kept = [d for d in detections if d.category in requested]
    pairs = overlapping_pairs(kept, domain.stacking)
    if pairs:
        a, b = pairs[0]
        return f"overlap {kept[a].category}/{kept[b].category}"
    return None


def match_detections(scene: Scene, detections: Sequence[SceneObject]) -> np.ndarray:
    """Returns N x 3 goal poses: the poses (centre, yaw) of the detections matched to the scene's objects.

    Hungarian matching on a cost of category (mismatch forbidden) and size (summed absolute log
    ratio of width and height), so the biggest detected book goes to the biggest test book.
    """
    n, m = len(scene), len(detections)
    forbidden = 1e6
    cost = np.full((n, m), forbidden)
    for i, o in enumerate(scene.objects):
        for j, d in enumerate(detections):
            if d.category == o.category:
                cost[i, j] = abs(math.log(d.width / o.width)) + abs(math.log(d.height / o.height))
    rows, cols = linear_sum_assignment(cost)
    if len(rows) < n or (cost[rows, cols] >= forbidden).any():
        raise BaselineError(f"scene {scene.id}: detections do not cover every test object")
    poses = np.zeros((n, 3))
    for i, j in zip(rows, cols):
        d, o = detections[j], scene.objects[i]
        # A box read with its sides the other way round (its width along the object's height) is
        # the object turned a quarter turn from the yaw the detector gave it.
        swapped = abs(math.log(d.width / o.height)) + abs(math.log(d.height / o.width)) < cost[i, j]
        poses[i] = (d.x, d.y, d.yaw + (math.pi / 2 if swapped else 0.0))
    return poses


@dataclass
class DalleBotRecord:
    """What the DALL-E-Bot-style baseline did for one goal."""

    attempts: int
    success: bool
    seconds: float
    reasons: list[str] = field(default_factory=list)


class DalleBot:
    """A DALL-E-Bot-style goal generator over a VLM backend and a detector."""

    def __init__(
        self,
        vlm: ImageGenerator,
        detector: Detector,
        domain: Domain,
        prompt_for: Callable[[Scene], str],
        fallback: RandNoColl,
        max_attempts: int = 10,
    ):
        self.vlm = vlm
        self.detector = detector
        self.domain = domain
        self.prompt_for = prompt_for
        self.fallback = fallback
        self.max_attempts = max_attempts

    def goal(self, scene: Scene, seed: int) -> tuple[np.ndarray, DalleBotRecord]:
        """Returns one goal (N x 3 poses) and the record of the attempts that made it.

        Attempt a prompts the VLM with seed attempt_seed(seed, a), and a failed goal's random
        layout draws from default_rng([seed, max_attempts]): reproducible, and no two goals
        share an image.
        """
        start = time.perf_counter()
        prompt = self.prompt_for(scene)
        reasons = []
        for a in range(self.max_attempts):
            image = self.vlm.generate([prompt], [attempt_seed(seed, a)])[0].image
            detections = self.detector.detect(image)
            reason = filter_detections(scene, detections, self.domain)
            if reason is None:
                poses = match_detections(scene, detections)
                poses[:, 2] = [fold_yaw(t, self.domain.symmetry(o.category)) for t, o in zip(poses[:, 2], scene.objects)]
                # Same contract as the diffusion goals: centres clipped so the test boxes fit as turned.
                poses[:, :2] = self.domain.ws.clip_centres(poses[:, :2], footprints(scene.sizes(), poses[:, 2]))
                return poses, DalleBotRecord(a + 1, True, time.perf_counter() - start, reasons)
            reasons.append(reason)
        xy = self.fallback.layout(scene, np.random.default_rng([seed, self.max_attempts]))
        return xy, DalleBotRecord(self.max_attempts, False, time.perf_counter() - start, reasons)


def attempt_seed(seed: int, attempt: int) -> int:
    """Returns the 63-bit VLM seed of one attempt of the goal seeded `seed`."""
    state = np.random.SeedSequence([int(seed), int(attempt)]).generate_state(1, dtype=np.uint64)[0]
    return int(state >> np.uint64(1))
