"""A rough prior of "tidy" scenes: where the procedural VLM puts each object it draws.

The prior is the stand-in's own world: the photo conventions of conf/vlm/conventions/photos.yaml
(the file `vlm.conventions` names, one block per scenario), written from etiquette and ergonomics guides and photo
collections, never from the project's functional rules. Photos are composed right-handed (the
canonical place setting and desk), then mirrored for a left-handed one; every position is drawn
with the spread the conventions give, and an object has several modes where photos differ (the
napkin beside the fork or under it), so scenes are diverse and, like a real text-to-image model's,
keep the project's rules only as often as photos happen to. The handedness it draws comes from the
words it was given, never from the domain being generated for. This module reads no rule: the
LLM's refinement is what brings a layout to the rules, and the refine stage measures how much.

Each object lies at the yaw its mode gives (drawn from its own generator, so that turning objects
changes no other draw); the placement keeps apart the axis-aligned boxes around the turned ones
(their footprints). A left-handed photo mirrors the yaws too (yaw -> pi - yaw).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Mapping, Sequence

import numpy as np

from lvdiffusor.domains import Domain
from lvdiffusor.geometry import fold_yaw, footprints
from lvdiffusor.scene import Workspace, free_spot, pairwise_overlap
from lvdiffusor.vlm.config import PhotoConventions, PhotoMode

# Mobility of the objects that the rest of a scene is arranged around (others: 1): the overlap
# relaxation barely moves them.
ANCHORS = {"plate": 0.05, "keyboard": 0.05, "monitor": 0.15}
# How many objects a placement beside an anchor (or in a corner) moves past, outward (inward).
PACK_STEPS = 8


def sample_sizes(categories: Sequence[str], domain: Domain, rng: np.random.Generator) -> np.ndarray:
    """Returns N x 2 (width, height) sizes drawn uniformly inside the vocabulary ranges.

    Round objects (equal width and height ranges) stay round.
    """
    sizes = np.empty((len(categories), 2))
    for i, c in enumerate(categories):
        spec = domain.vocabulary[c]
        u = rng.random(2)
        if tuple(spec.width) == tuple(spec.height):
            u[1] = u[0]
        sizes[i, 0] = spec.width[0] + u[0] * (spec.width[1] - spec.width[0])
        sizes[i, 1] = spec.height[0] + u[1] * (spec.height[1] - spec.height[0])
    return sizes


@dataclass
class TidyLayout:
    """The centres and yaws (radians) of a tidy photo's objects, and the pairs (upper, lower) that
    rest on each other on purpose (a fork on its napkin, a bowl on the plate): the relaxation
    keeps them."""

    xy: np.ndarray
    resting: list[tuple[int, int]] = field(default_factory=list)
    yaw: np.ndarray | None = None

    def yaws(self) -> np.ndarray:
        return self.yaw if self.yaw is not None else np.zeros(len(self.xy))


def mirror_yaws(yaws: np.ndarray, symmetries: Sequence[str]) -> np.ndarray:
    """Returns the yaws of the mirror image in x (a left-handed photo of a right-handed one), each
    folded by its object's symmetry (an upright keyboard stays at 0, a cup's handle turns left)."""
    mirrored = math.pi - np.asarray(yaws, dtype=np.float64)
    return np.array([float(fold_yaw(y, s)) + 0.0 for y, s in zip(mirrored, symmetries)])


def tidy_layout(
    categories: Sequence[str],
    sizes: np.ndarray,
    photos: PhotoConventions,
    ws: Workspace,
    handedness: str,
    rng: np.random.Generator,
    turn_rng: np.random.Generator | None = None,
    symmetry: Mapping[str, str] | None = None,
) -> TidyLayout:
    """Returns a tidy arrangement of the objects as photos of this scenario show them, for the
    given hand: the root (plate, keyboard) near the front, then each object by one of its modes,
    in the conventions' order. Objects the conventions have no place for go to the freest spot.

    Yaws come from `turn_rng` (None: every object upright); an object whose `symmetry` is full
    (round) stays at yaw 0."""
    cats = list(categories)
    sizes = np.asarray(sizes, dtype=np.float64)
    n = len(cats)
    xy = np.zeros((n, 2))
    yaw = np.zeros(n)
    fps = sizes.copy()  # the footprints: the axis-aligned boxes around the objects as turned
    placed = np.zeros(n, dtype=bool)
    resting: list[tuple[int, int]] = []
    round_ = {c for c, sym in (symmetry or {}).items() if sym == "full"}

    def turn(i: int, spread: Sequence[float]) -> None:
        if turn_rng is None or cats[i] in round_:
            return
        yaw[i] = float(fold_yaw(math.radians(_draw(turn_rng, spread)), "none"))
        fps[i] = footprints(sizes[i : i + 1], yaw[i : i + 1])[0]

    root = photos.root
    r = cats.index(root.category) if root.category in cats else None
    if r is not None:
        turn(r, root.yaw)
    root_wh = fps[r] if r is not None else np.asarray(root.size, dtype=np.float64)
    root_xy = np.array([_draw(rng, root.x), -ws.height / 2 + max(_draw(rng, root.front_gap), 0.0) + root_wh[1] / 2])
    if r is not None:
        xy[r], placed[r] = root_xy, True

    def anchor_of(names: Sequence[str]) -> tuple[np.ndarray, np.ndarray, int | None] | None:
        for name in names:
            drawn = [k for k, c in enumerate(cats) if c == name and placed[k]]
            if drawn:
                return xy[drawn[0]], fps[drawn[0]], drawn[0]
            if name == root.category:  # not in this scene: the others still lie around its place
                return root_xy, root_wh, None
        return None

    for name, modes in photos.objects.items():
        previous: int | None = None
        first_mode = modes[0]
        for i in (k for k, c in enumerate(cats) if c == name and not placed[k]):
            if previous is not None:  # a second one lies beside the first, as the first lies
                side = 1.0 if modes[0].side != "left" else -1.0
                turn(i, first_mode.yaw)
                xy[i] = _beside(xy[previous], fps[previous], fps[i], side, _gap(rng, photos.repeat_gap),
                                xy[previous, 1], xy, fps, placed)
            else:
                chosen = _choose(modes, rng, anchor_of)
                if chosen is None:
                    continue
                mode, anchor = chosen
                first_mode = mode
                turn(i, mode.yaw)
                xy[i], rests_on = _place(mode, anchor, fps[i], ws, xy, fps, placed, rng)
                if rests_on is not None:
                    resting.append((i, rests_on))
            placed[i] = True
            previous = i
    for i in np.flatnonzero(~placed):
        xy[i] = free_spot(fps[i], xy[placed], fps[placed], ws, rng)
        placed[i] = True
    xy = ws.clip_centres(xy, fps)
    if handedness == "left":
        xy[:, 0] = -xy[:, 0]
        if turn_rng is not None:
            yaw = mirror_yaws(yaw, [(symmetry or {}).get(c, "none") for c in cats])
    return TidyLayout(xy, resting, yaw)


def _draw(rng: np.random.Generator, spread: Sequence[float]) -> float:
    return float(rng.normal(spread[0], spread[1])) if spread[1] > 0 else float(spread[0])


def _gap(rng: np.random.Generator, spread: Sequence[float]) -> float:
    return max(_draw(rng, spread), 0.0)


def _choose(modes: Sequence[PhotoMode], rng: np.random.Generator, anchor_of):
    """Returns (mode, anchor) of one draw among the modes by their p; a mode none of whose
    anchors is drawn passes to the next one (in order, round); None when no mode can be used."""
    u = rng.random()
    cum = np.cumsum([m.p for m in modes])
    first = min(int(np.searchsorted(cum, u, side="right")), len(modes) - 1)
    for k in range(len(modes)):
        mode = modes[(first + k) % len(modes)]
        if mode.at == "corner":
            return mode, None
        anchor = anchor_of(mode.anchor)
        if anchor is not None:
            return mode, anchor
    return None


def _place(mode: PhotoMode, anchor, wh: np.ndarray, ws: Workspace, xy: np.ndarray, sizes: np.ndarray,
           placed: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, int | None]:
    """Returns the centre one mode gives an object of size `wh`, and the index it rests on (resting)."""
    gap = _gap(rng, mode.gap)
    side = 1.0 if mode.side == "right" else -1.0
    if mode.at == "corner":
        return _corner(wh, side, gap, ws, xy, sizes, placed), None
    a_xy, a_wh, a_index = anchor
    if mode.at == "beside":
        return _beside(a_xy, a_wh, wh, side, gap, a_xy[1] + _draw(rng, mode.dy), xy, sizes, placed), None
    if mode.at == "resting":
        return np.array([a_xy[0] + _draw(rng, mode.dx), a_xy[1] + _draw(rng, mode.dy)]), a_index
    sign = 1.0 if mode.at == "above" else -1.0
    return np.array([a_xy[0] + _draw(rng, mode.dx), a_xy[1] + sign * (a_wh[1] / 2 + gap + wh[1] / 2)]), None


def _blocking(x: float, y: float, wh: np.ndarray, xy: np.ndarray, sizes: np.ndarray, placed: np.ndarray) -> np.ndarray:
    """Returns the indices of the placed boxes that a box of size `wh` at (x, y) would overlap."""
    reach = (sizes + wh) / 2
    hit = (np.abs(xy[:, 0] - x) < reach[:, 0]) & (np.abs(xy[:, 1] - y) < reach[:, 1]) & placed
    return np.flatnonzero(hit)


def _beside(a_xy, a_wh, wh, side: float, gap: float, y: float, xy, sizes, placed) -> np.ndarray:
    """Returns the centre `gap` outward (side -1: left, +1: right) of the anchor's edge, moved
    further out past whatever already lies there (the napkin beyond the fork)."""
    u = side * a_xy[0] + a_wh[0] / 2 + gap + wh[0] / 2  # the outward coordinate s * x
    for _ in range(PACK_STEPS):
        hits = _blocking(side * u, y, wh, xy, sizes, placed)
        if not len(hits):
            break
        u = float(np.max(side * xy[hits, 0] + sizes[hits, 0] / 2)) + gap + wh[0] / 2
    return np.array([side * u, y])


def _corner(wh, side: float, gap: float, ws: Workspace, xy, sizes, placed) -> np.ndarray:
    """Returns the centre in the back corner on `side`, moved inward past what is already there."""
    y = ws.height / 2 - gap - wh[1] / 2
    u = ws.width / 2 - gap - wh[0] / 2
    for _ in range(PACK_STEPS):
        hits = _blocking(side * u, y, wh, xy, sizes, placed)
        if not len(hits):
            break
        u = float(np.min(side * xy[hits, 0] - sizes[hits, 0] / 2)) - gap - wh[0] / 2
    return np.array([side * u, y])


def relax_overlaps(
    xy: np.ndarray,
    sizes: np.ndarray,
    categories: Sequence[str],
    ws: Workspace,
    stacking: dict[str, str],
    resting: Sequence[tuple[int, int]] = (),
    iterations: int = 30,
    margin: float = 0.004,
) -> np.ndarray:
    """Returns centres pushed apart until no two boxes overlap (stacked pairs, and the `resting`
    pairs of index (upper, lower) that a photo lays on each other, excepted).

    Each overlapping pair moves apart along its axis of least penetration, anchors (plate,
    keyboard) hardly at all; centres stay inside the workspace. Gives up after `iterations`.
    """
    xy = ws.clip_centres(np.array(xy, dtype=np.float64), sizes)
    n = len(xy)
    if n < 2:
        return xy
    cats = list(categories)
    allowed = np.array(
        [[stacking.get(a) == b or stacking.get(b) == a for b in cats] for a in cats], dtype=bool
    )
    for i, j in resting:
        allowed[i, j] = allowed[j, i] = True
    weight = np.array([ANCHORS.get(c, 1.0) for c in cats])
    for _ in range(iterations):
        area = pairwise_overlap(xy, sizes)
        area[allowed] = 0.0
        if not (area > 1e-7).any():
            break
        d = xy[None, :, :] - xy[:, None, :]  # from i to j
        reach = (sizes[:, None, :] + sizes[None, :, :]) / 2 + margin
        pen = reach - np.abs(d)  # > 0 on both axes where boxes overlap
        axis = np.argmin(pen, axis=2)
        push = np.zeros_like(xy)
        ii, jj = np.nonzero(np.triu(area > 1e-7))
        for i, j in zip(ii, jj):
            a = axis[i, j]
            sign = np.sign(d[i, j, a]) or 1.0
            share = weight[i] / (weight[i] + weight[j])  # the lighter object moves more
            push[i, a] -= sign * pen[i, j, a] * share
            push[j, a] += sign * pen[i, j, a] * (1 - share)
        xy = ws.clip_centres(xy + push, sizes)
    return xy
