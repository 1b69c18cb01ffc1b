"""Lookup: the retrieval baseline. Does the model add anything over a table of its training data?

For a test configuration (categories and sizes, no poses), the K nearest training layouts of the
`full` dataset that give distinct goals are copied onto the test objects:

1. the training scenes are ranked by how far their multiset of categories is from the test's
   (fewest objects to add or drop: the same objects first), then by how well their objects' sizes
   fit the test objects' (the Hungarian matching cost on category and |log| size ratio, as
   DALL-E-Bot-style matches detections);
2. each test object takes the pose (centre and yaw) of the training object it is matched to, its centre
   clipped so its box lies inside the workspace;
3. the K goals are the first K in that order that are distinct: a layout whose copied positions
   equal (to 0.1 mm, the rounding lvdiffusor.placement checks at) those of one taken already adds
   nothing and is passed over. This is how ours' K goals are diversified (K samples, pushed apart),
   not K copies of one layout: when the layouts with the same objects give fewer than K distinct
   goals, the nearest other multisets fill in (their goals are counted, `goals_other_objects`);
   only when the whole training table gives fewer than K distinct goals do they repeat in order
   (the scenes where they do are counted, `scenes_fewer_distinct`);
4. a test object left without a match (its category is missing from the layout) goes to the
   random spot, of `tries`, that overlaps the placed boxes least (lvdiffusor.scene.free_spot).

Nothing is learnt and nothing is random but step 4's placement, so Lookup's goals are a
deterministic function of the training data.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from lvdiffusor.domains import Domain
from lvdiffusor.evaluation.baselines import BaselineError
from lvdiffusor.geometry import footprints
from lvdiffusor.scene import Scene, free_spot

FORBIDDEN = 1e6
DISTINCT_DECIMALS = 4  # goals equal when rounded to 0.1 mm are one goal (lvdiffusor.placement's rounding)


@dataclass(frozen=True)
class Neighbour:
    """A training layout taken for a test configuration: the poses (x, y, yaw) it gives the test
    objects (NaN where none of its objects is matched) and whether its objects differ from the test's."""

    layout: Scene
    xy: np.ndarray
    other_objects: bool


@dataclass(frozen=True)
class LookupGoals:
    """Lookup's K goals of one test configuration."""

    goals: np.ndarray  # K x N x 3 poses
    distinct: int  # distinct goals among them (< K: the training table holds no more, and they repeat)
    other_objects: int  # goals copied from a layout whose multiset of categories differs from the test's


def match_objects(test: Scene, layout: Scene) -> tuple[float, dict[int, int]]:
    """Returns (cost, {test object: layout object}) of the category-and-size matching."""
    cost = np.full((len(test), len(layout)), FORBIDDEN)
    for i, o in enumerate(test.objects):
        for j, d in enumerate(layout.objects):
            if d.category == o.category:
                cost[i, j] = abs(math.log(d.width / o.width)) + abs(math.log(d.height / o.height))
    rows, cols = linear_sum_assignment(cost)
    pairs = {int(i): int(j) for i, j in zip(rows, cols) if cost[i, j] < FORBIDDEN}
    return float(sum(cost[i, j] for i, j in pairs.items())), pairs


class Lookup:
    """K nearest training layouts per test configuration, mapped onto its objects."""

    def __init__(self, domain: Domain, train: Sequence[Scene], tries: int = 200):
        if not train:
            raise BaselineError(f"domain {domain.name}: Lookup needs training layouts, got none")
        self.domain = domain
        self.train = list(train)
        # Each layout's multiset of categories as counts (layouts x categories), so that a test
        # scene's distance to every layout is one array operation.
        self._columns = {c: k for k, c in enumerate(dict.fromkeys(c for s in self.train for c in s.categories))}
        self._counts = np.zeros((len(self.train), len(self._columns)), dtype=np.int64)
        for row, s in enumerate(self.train):
            for c in s.categories:
                self._counts[row, self._columns[c]] += 1
        self.tries = tries

    def multiset_distances(self, scene: Scene) -> np.ndarray:
        """Returns, for every training layout, how many objects must be added or dropped to turn the
        scene's multiset of categories into the layout's."""
        want = np.zeros(len(self._columns), dtype=np.int64)
        unseen = 0  # objects of a category no layout holds: each one to drop, whatever the layout
        for c in scene.categories:
            if c in self._columns:
                want[self._columns[c]] += 1
            else:
                unseen += 1
        return np.abs(self._counts - want).sum(axis=1) + unseen

    def neighbours(self, scene: Scene, k: int) -> list[Neighbour]:
        """Returns the (at most) k nearest training layouts that give distinct goals, the nearest first."""
        dist = self.multiset_distances(scene)
        chosen: list[Neighbour] = []
        keys: list[np.ndarray] = []
        for d in np.unique(dist):  # the same objects first, then one object more or fewer, ...
            ring = np.flatnonzero(dist == d)
            ranked = sorted(((match_objects(scene, self.train[j]), j) for j in ring), key=lambda r: (r[0][0], r[1]))
            for (_, pairs), j in ranked:
                xy = self._copied(scene, self.train[j], pairs)
                key = np.round(xy, DISTINCT_DECIMALS)
                if any(np.array_equal(key, taken, equal_nan=True) for taken in keys):
                    continue  # the same goal as one taken already
                keys.append(key)
                chosen.append(Neighbour(self.train[j], xy, bool(d > 0)))
                if len(chosen) == k:
                    return chosen
        return chosen

    def draw(self, scene: Scene, num_samples: int, rng: np.random.Generator) -> LookupGoals:
        """Returns K x N x 3 goal poses copied from the K nearest distinct training layouts (they
        repeat in order where the table holds fewer), with how many are distinct and how many come
        from a layout of other objects."""
        near = self.neighbours(scene, num_samples)
        order = [near[i % len(near)] for i in range(num_samples)]
        goals = np.stack([self._fill(scene, n.xy, rng) if np.isnan(n.xy).any() else n.xy for n in order])
        return LookupGoals(goals, len(near), sum(n.other_objects for n in order))

    def goals(self, scene: Scene, num_samples: int, rng: np.random.Generator) -> np.ndarray:
        """Returns K x N x 3 goal poses copied from the nearest distinct training layouts (draw)."""
        return self.draw(scene, num_samples, rng).goals

    def _copied(self, scene: Scene, layout: Scene, pairs: dict[int, int]) -> np.ndarray:
        """Returns the N x 3 poses of `layout`'s objects matched to the test objects (their centres
        and yaws), each centre clipped into the workspace with the test object's box as turned;
        NaN where none is matched."""
        poses = np.full((len(scene), 3), np.nan)
        for i, j in pairs.items():
            poses[i] = (layout.objects[j].x, layout.objects[j].y, layout.objects[j].yaw)
        known = ~np.isnan(poses[:, 0])
        poses[known, :2] = self.domain.ws.clip_centres(poses[known, :2],
                                                       footprints(scene.sizes()[known], poses[known, 2]))
        return poses

    def _fill(self, scene: Scene, poses: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Returns poses with the unmatched (NaN) objects placed upright where they overlap nothing placed."""
        known = ~np.isnan(poses[:, 0])
        poses = poses.copy()
        poses[~known, 2] = 0.0
        sizes = footprints(scene.sizes(), poses[:, 2])
        for i in np.flatnonzero(~known):
            poses[i, :2] = free_spot(sizes[i], poses[known, :2], sizes[known], self.domain.ws, rng, tries=self.tries)
            known[i] = True
        return poses
