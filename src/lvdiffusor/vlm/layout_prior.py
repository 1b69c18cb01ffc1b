"""A rough prior of "tidy" scenes: where the procedural VLM puts each object it draws.

Layouts are built right-handed (the canonical place setting and desk), then mirrored for a
left-handed one, with random offsets, spacing and sizes so that scenes are diverse. Which
object goes on which side, and what stands behind or on what, comes from the scenario's
functional rules read for a right-handed user (`Rule.direction` in the canonical frame), so
the prior and `lvdiffusor.functional.check_rules` agree on what tidy means. This is a stand-in
for what a text-to-image model has learnt from photos, not a solver: the handedness it draws
comes from the words it was given, never from the domain being generated for.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from lvdiffusor.domains import Domain
from lvdiffusor.names import DINNER
from lvdiffusor.scene import Workspace, free_spot, pairwise_overlap

# Mobility of the objects that the rest of a scene is arranged around (others: 1): the overlap
# relaxation barely moves them.
ANCHORS = {"plate": 0.05, "keyboard": 0.05, "monitor": 0.15}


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


def tidy_layout(
    categories: Sequence[str],
    sizes: np.ndarray,
    domain: Domain,
    handedness: str,
    rng: np.random.Generator,
) -> np.ndarray:
    """Returns N x 2 centres of a tidy arrangement of the objects, for the given hand.

    Objects the prior has no place for (a second plate, say) go to the freest spot found.
    """
    sizes = np.asarray(sizes, dtype=np.float64)
    place = _dinner if domain.scenario == DINNER else _office
    xy, placed = place(list(categories), sizes, domain, rng)
    for i in np.flatnonzero(~placed):
        xy[i] = free_spot(sizes[i], xy[placed], sizes[placed], domain.ws, rng)
        placed[i] = True
    if handedness == "left":
        xy[:, 0] = -xy[:, 0]
    return xy


def _first(categories: list[str], name: str | None) -> int | None:
    return categories.index(name) if name in categories else None


# The prior draws the canonical right-handed layout: the scenario's rules read for this user.
CANONICAL = "right"


def _canonical_sides(domain: Domain, anchor: str) -> dict[str, float]:
    """Returns {category: -1 (left) or +1 (right)} of the side rules to `anchor`, canonical frame."""
    sides: dict[str, float] = {}
    for rule in domain.rules:
        if rule.is_side and rule.anchor == anchor:
            sides.setdefault(rule.object, rule.direction(CANONICAL)[1])
    return sides


def _root(domain: Domain) -> str:
    """Returns the category most rules are anchored on (the plate, the keyboard)."""
    anchors = [r.anchor for r in domain.rules]
    return max(dict.fromkeys(anchors), key=anchors.count)


def _columns(domain: Domain, root: str) -> dict[float, list[str]]:
    """Returns the categories set in a column beside the root on each side, inner first: those
    with a side rule to the root and no other place (neither behind or in front of something,
    nor the support of a stacked object), each after the column neighbour it is anchored on."""
    sides = _canonical_sides(domain, root)
    placed_elsewhere = {r.object for r in domain.rules if r.kind in ("behind", "in_front")} | set(domain.stacking.values())
    members = [c for c in sides if c not in placed_elsewhere]
    depth = {c: 0 for c in members}
    for _ in members:  # a column neighbour's anchor comes first; a cycle just stops deepening
        for r in domain.rules:
            if r.is_side and r.object in depth and r.anchor in depth and r.anchor != r.object:
                depth[r.object] = max(depth[r.object], min(depth[r.anchor] + 1, len(members)))
    ordered = sorted(members, key=lambda c: depth[c])  # stable: rule order among equals
    return {sign: [c for c in ordered if sides[c] == sign] for sign in (-1.0, 1.0)}


def _dinner(categories: list[str], sizes: np.ndarray, domain: Domain, rng: np.random.Generator):
    """Returns (centres, placed) of the right-handed place setting, read from the scenario's
    rules: the root (the plate) in front; beside it a column on each side of what the rules put
    there (fork and napkin left, knife and spoon right); what is behind a column's object above
    it (the glass above the knife); the first of what is behind the root above it (the bowl);
    a stacking support (the saucer) on its side beyond the columns, its object on it (the cup).
    """
    n = len(categories)
    xy = np.zeros((n, 2))
    placed = np.zeros(n, dtype=bool)
    ws = domain.ws
    root = _root(domain)
    sides = _canonical_sides(domain, root)
    columns = _columns(domain, root)
    p = _first(categories, root)
    plate_xy = np.array([rng.normal(0.0, 0.03), -0.06 + rng.normal(0.0, 0.025)])
    plate_wh = sizes[p] if p is not None else np.array([0.26, 0.26])
    if p is not None:
        xy[p], placed[p] = plate_xy, True
    top = plate_xy[1] + plate_wh[1] / 2

    def column(names: Sequence[str], direction: float) -> float:
        # Each object hugs the previous one, outward from the plate's edge.
        edge = plate_xy[0] + direction * plate_wh[0] / 2
        for name in names:
            for i in (k for k, c in enumerate(categories) if c == name and not placed[k]):
                gap = rng.uniform(0.008, 0.03)
                xy[i, 0] = edge + direction * (gap + sizes[i, 0] / 2)
                xy[i, 1] = plate_xy[1] + rng.normal(0.0, 0.012)
                edge = xy[i, 0] + direction * sizes[i, 0] / 2
                placed[i] = True
        return edge

    edge = {sign: column(names, sign) for sign, names in columns.items()}

    # Above a column's object: a row outward from it, on the side the rules give (s = +1: right).
    above: dict[float, float] = {}
    for rule in domain.rules:
        if rule.kind != "behind" or not any(rule.anchor in names for names in columns.values()):
            continue
        s = sides.get(rule.object, sides[rule.anchor])
        a = _first(categories, rule.anchor)
        above_x = xy[a, 0] if a is not None else plate_xy[0] + s * plate_wh[0] / 2 + s * 0.03
        above_y = (xy[a, 1] + sizes[a, 1] / 2) if a is not None else top
        for i in (k for k, c in enumerate(categories) if c == rule.object and not placed[k]):
            gap = rng.uniform(0.01, 0.035)
            xy[i] = [above_x + s * rng.normal(0.01, 0.01), above_y + gap + sizes[i, 1] / 2]
            above_x += s * (sizes[i, 0] + rng.uniform(0.01, 0.03))  # a second one stands beside it
            placed[i] = True
        above.setdefault(s, above_x)

    for rule in domain.rules:
        if rule.kind != "behind" or rule.anchor != root:
            continue
        behind = [k for k, c in enumerate(categories) if c == rule.object and not placed[k]]
        for i in behind[:1]:  # a second one has no place in a setting: it goes to a free spot
            xy[i] = [plate_xy[0] + rng.normal(0.0, 0.015), top + rng.uniform(0.01, 0.03) + sizes[i, 1] / 2]
            placed[i] = True

    # A support takes the far corner of its side, beyond the column and what is above it.
    for obj, support in domain.stacking.items():
        s_i, o_i = _first(categories, support), _first(categories, obj)
        holder = s_i if s_i is not None else o_i
        if holder is None or placed[holder]:
            continue
        s = sides.get(support, sides.get(obj, 1.0))
        w, h = sizes[holder]
        x = s * max(s * edge[s], s * above.get(s, edge[s])) + s * rng.uniform(0.0, 0.03) + s * w / 2
        x = s * min(s * x, ws.width / 2 - w / 2 - rng.uniform(0.0, 0.02))
        y = plate_xy[1] + plate_wh[1] * rng.uniform(0.25, 0.45)
        xy[holder], placed[holder] = [x, y], True
        if s_i is not None and o_i is not None:
            xy[o_i], placed[o_i] = xy[s_i] + rng.normal(0.0, 0.004, 2), True
    return xy, placed


def _office(categories: list[str], sizes: np.ndarray, domain: Domain, rng: np.random.Generator):
    """Returns (centres, placed) of the right-handed desk: the keyboard in front, the monitor
    behind it at the back centre, the mouse beside the keyboard; the mouse and the rest (packed
    in rows) on the side the scenario's rules give them (the dominant side for a mouse, mug or
    pen, the other for books)."""
    n = len(categories)
    xy = np.zeros((n, 2))
    placed = np.zeros(n, dtype=bool)
    ws = domain.ws
    hy = ws.height / 2
    k = _first(categories, "keyboard")
    kb_wh = sizes[k] if k is not None else np.array([0.42, 0.14])
    kb_xy = np.array([rng.normal(0.0, 0.04), -hy + rng.uniform(0.08, 0.16) + kb_wh[1] / 2])
    if k is not None:
        xy[k], placed[k] = kb_xy, True
    fixed = [(kb_xy, kb_wh)]
    m = _first(categories, "monitor")
    if m is not None:
        y = kb_xy[1] + kb_wh[1] / 2 + rng.uniform(0.05, 0.12) + sizes[m, 1] / 2
        y = min(y, hy - sizes[m, 1] / 2 - rng.uniform(0.0, 0.03))
        xy[m], placed[m] = [kb_xy[0] + rng.normal(0.0, 0.02), y], True
        fixed.append((xy[m].copy(), sizes[m]))
    sides = _canonical_sides(domain, "keyboard")
    mouse = _first(categories, "mouse")
    if mouse is not None:
        s = sides.get("mouse", 1.0)
        xy[mouse] = [kb_xy[0] + s * kb_wh[0] / 2 + s * rng.uniform(0.03, 0.08) + s * sizes[mouse, 0] / 2,
                     kb_xy[1] + rng.normal(0.0, 0.015)]
        placed[mouse] = True
        fixed.append((xy[mouse].copy(), sizes[mouse]))

    for sign in (1.0, -1.0):  # the right side first
        items = [i for i, c in enumerate(categories) if not placed[i] and sides.get(c) == sign]
        items.sort(key=lambda i: _DESK_DEPTH.get(categories[i], 1))
        _pack_rows(items, sign, kb_xy[0], xy, placed, sizes, fixed, ws, rng)
    return xy, placed


# Front-row things first (at hand), the lamp and the books towards the back.
_DESK_DEPTH = {"notebook": 0, "phone": 0, "pen": 0, "mug": 1, "laptop": 1, "book": 2, "lamp": 3}


def _pack_rows(
    items: list[int],
    direction: float,
    anchor_x: float,
    xy: np.ndarray,
    placed: np.ndarray,
    sizes: np.ndarray,
    fixed: list[tuple[np.ndarray, np.ndarray]],
    ws: Workspace,
    rng: np.random.Generator,
) -> None:
    """Places `items` in rows outward from the fixed objects, front row first (a shelf packer).

    Works in the outward coordinate s = direction * x, so one code serves both sides.
    """
    hx, hy = ws.width / 2, ws.height / 2
    row_y0 = -hy + rng.uniform(0.03, 0.08)
    row_h = 0.0
    cursor = None
    for i in items:
        w, h = sizes[i]
        for _ in range(2):  # at most one new row per object
            band = (row_y0, row_y0 + h)
            inner = max(
                [direction * (f_xy[0] + direction * f_wh[0] / 2) for f_xy, f_wh in fixed
                 if f_xy[1] - f_wh[1] / 2 < band[1] and f_xy[1] + f_wh[1] / 2 > band[0]]
                + [direction * anchor_x]  # never on the wrong side of the keyboard's centre
            )
            start = max(cursor if cursor is not None else -hx, inner) + rng.uniform(0.02, 0.05)
            if start + w <= hx or cursor is None:
                break
            row_y0, row_h, cursor = row_y0 + row_h + rng.uniform(0.02, 0.05), 0.0, None
        x = direction * (start + w / 2)
        y = row_y0 + h / 2 + rng.uniform(0.0, 0.02)
        xy[i], placed[i] = [x, y], True
        cursor = start + w
        row_h = max(row_h, h)


def relax_overlaps(
    xy: np.ndarray,
    sizes: np.ndarray,
    categories: Sequence[str],
    ws: Workspace,
    stacking: dict[str, str],
    iterations: int = 30,
    margin: float = 0.004,
) -> np.ndarray:
    """Returns centres pushed apart until no two boxes overlap (stacked pairs excepted).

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
