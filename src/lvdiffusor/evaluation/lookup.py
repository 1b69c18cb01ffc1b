"""Lookup: the retrieval baseline. Does the model add anything over a table of its training data?

For a test configuration (categories and sizes, no poses), the K training layouts of the `full`
dataset nearest to it are copied onto the test objects:

1. candidates are the training scenes with the same multiset of categories; when there is none,
   those whose multiset is nearest (fewest objects to add or drop);
2. they are ranked by how well their objects' sizes fit the test objects' (the Hungarian
   matching cost on category and |log| size ratio, as DALL-E-Bot-style matches detections), and
   the K best are taken, the best first (fewer than K candidates: they repeat in order);
3. each test object takes the position of the training object it is matched to; a test object
   left without one (its category is missing from the layout) goes to the random spot, of
   `tries`, that overlaps the placed boxes least (lvdiffusor.scene.free_spot), and every centre is
   clipped so its box lies inside the workspace.

Nothing is learnt and nothing is random but step 3's placement, so Lookup's goals are a
deterministic function of the training data.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from lvdiffusor.domains import Domain
from lvdiffusor.evaluation.baselines import BaselineError
from lvdiffusor.scene import Scene, free_spot

FORBIDDEN = 1e6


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


def multiset_distance(a: Counter, b: Counter) -> int:
    """Returns how many objects must be added or dropped to turn multiset a into b."""
    return sum(((a - b) + (b - a)).values())


class Lookup:
    """K nearest training layouts per test configuration, mapped onto its objects."""

    def __init__(self, domain: Domain, train: Sequence[Scene], tries: int = 200):
        if not train:
            raise BaselineError(f"domain {domain.name}: Lookup needs training layouts, got none")
        self.domain = domain
        self.train = list(train)
        self.multisets = [Counter(s.categories) for s in self.train]
        self.tries = tries

    def neighbours(self, scene: Scene, k: int) -> list[tuple[Scene, dict[int, int]]]:
        """Returns the k nearest training layouts with their matchings, the nearest first."""
        want = Counter(scene.categories)
        dist = np.array([multiset_distance(want, m) for m in self.multisets])
        near = np.flatnonzero(dist == dist.min())
        ranked = sorted(((match_objects(scene, self.train[j]), j) for j in near), key=lambda r: (r[0][0], r[1]))
        chosen = [(self.train[j], pairs) for (_, pairs), j in ranked[:k]]
        return [chosen[i % len(chosen)] for i in range(k)]

    def goals(self, scene: Scene, num_samples: int, rng: np.random.Generator) -> np.ndarray:
        """Returns K x N x 2 goal centres copied from the nearest training layouts."""
        sizes = scene.sizes()
        out = []
        for layout, pairs in self.neighbours(scene, num_samples):
            xy = np.full((len(scene), 2), np.nan)
            for i, j in pairs.items():
                xy[i] = (layout.objects[j].x, layout.objects[j].y)
            out.append(self._fill(scene, xy, rng) if np.isnan(xy).any() else self.domain.ws.clip_centres(xy, sizes))
        return np.stack(out)

    def _fill(self, scene: Scene, xy: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Returns xy with the unmatched (NaN) objects placed where they overlap nothing placed."""
        sizes = scene.sizes()
        known = ~np.isnan(xy[:, 0])
        xy = xy.copy()
        xy[known] = self.domain.ws.clip_centres(xy[known], sizes[known])
        for i in np.flatnonzero(~known):
            xy[i] = free_spot(sizes[i], xy[known], sizes[known], self.domain.ws, rng, tries=self.tries)
            known[i] = True
        return xy
