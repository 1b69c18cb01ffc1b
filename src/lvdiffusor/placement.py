"""Placement by optimisation: positions that keep a domain's functional rules, with no
overlaps and inside the workspace, as close as possible to target positions. Used by the rules
reasoner (lvdiffusor.llm.rules) and by the goal repair before execution (lvdiffusor.sim).

The rules become hinge penalties (scipy L-BFGS-B, analytic gradient, bounds that keep every box
inside the workspace), raised in a few steps so that a start on the wrong side can still cross
over before the overlap penalty stiffens. The relations (their directions from `Rule.direction`),
with their margins:

- side: the object's centre lies beyond the anchor's edge on that side, by `RULE_GAP`;
- behind / in_front: the same along y (the far / near edge of the anchor);
- stacked: the object's centre sits on the anchor's centre (the cup on its saucer);
- no two boxes overlap (stacking pairs excepted), with `CLEARANCE` between them.

These margins are stricter than the centre comparisons of `lvdiffusor.functional`, so that a
layout the optimiser accepts passes those checks with room to spare after rounding.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize
from threadpoolctl import ThreadpoolController

from lvdiffusor.domains import Domain
from lvdiffusor.functional import has_collision, is_functional, out_of_workspace
from lvdiffusor.scene import Scene, SceneObject

RULE_GAP = 0.01
CLEARANCE = 0.004
# Keeps boxes this far inside the workspace, so that 0.1 mm rounding cannot push them out.
INSET = 1e-3
PENALTY_STEPS = (10.0, 1e3, 1e5)
MAX_ITER = 300
# L-BFGS-B calls BLAS on 16-number vectors: threads only cost there, and on a shared machine
# they cost 10-20x. Found once; limiting it per call is cheap.
_THREADPOOLS = ThreadpoolController()
# The limit is process-wide: overlapping limits from server threads could restore it wrongly.
_LIMIT_LOCK = threading.Lock()


@dataclass(frozen=True)
class Constraints:
    """The rules of one object list, as index arrays over its objects."""

    # hinge rows: s * (p[i, axis] - p[j, axis]) >= d
    hinge_i: np.ndarray
    hinge_j: np.ndarray
    hinge_axis: np.ndarray
    hinge_sign: np.ndarray
    hinge_d: np.ndarray
    # stacked pairs (object, support): their centres coincide
    stack_i: np.ndarray
    stack_j: np.ndarray
    # pairs that must not overlap, and their minimum centre distances per axis
    pair_a: np.ndarray
    pair_b: np.ndarray
    pair_min: np.ndarray  # (P, 2)


def build_constraints(domain: Domain, categories: list[str], sizes: np.ndarray) -> Constraints:
    """Returns the hinge, stacking and overlap rows of the domain's rules for these objects."""
    by_cat: dict[str, list[int]] = {}
    for i, c in enumerate(categories):
        by_cat.setdefault(c, []).append(i)
    hi, hj, ax, sg, dd, si, sj = [], [], [], [], [], [], []
    for rule in domain.rules:
        objs, anchors = by_cat.get(rule.object, []), by_cat.get(rule.anchor, [])
        if not objs or not anchors:
            continue
        a = anchors[0]  # as in functional.check_rules: every instance against the first anchor
        for i in objs:
            if i == a:
                continue
            d = rule.direction(domain.handedness)
            if d is None:  # stacked
                si.append(i)
                sj.append(a)
                continue
            axis, sign = d
            hi.append(i)
            hj.append(a)
            ax.append(axis)
            sg.append(sign)
            dd.append(sizes[a, axis] / 2.0 + RULE_GAP)
    stacked = {(c, s) for c, s in domain.stacking.items()}
    pa_, pb_ = [], []
    for a in range(len(categories)):
        for b in range(a + 1, len(categories)):
            if (categories[a], categories[b]) in stacked or (categories[b], categories[a]) in stacked:
                continue
            pa_.append(a)
            pb_.append(b)
    pa = np.array(pa_, dtype=int)
    pb = np.array(pb_, dtype=int)
    pair_min = (sizes[pa] + sizes[pb]) / 2.0 + CLEARANCE if len(pa) else np.zeros((0, 2))
    return Constraints(
        np.array(hi, dtype=int), np.array(hj, dtype=int), np.array(ax, dtype=int),
        np.array(sg, dtype=float), np.array(dd, dtype=float),
        np.array(si, dtype=int), np.array(sj, dtype=int), pa, pb, pair_min,
    )


def violation(c: Constraints, p: np.ndarray) -> tuple[float, np.ndarray]:
    """Returns the summed squared violation of the constraints at positions p and its gradient."""
    val = 0.0
    grad = np.zeros_like(p)
    if len(c.hinge_i):
        r = c.hinge_d - c.hinge_sign * (p[c.hinge_i, c.hinge_axis] - p[c.hinge_j, c.hinge_axis])
        r = np.maximum(r, 0.0)
        val += float(r @ r)
        g = -2.0 * r * c.hinge_sign
        np.add.at(grad, (c.hinge_i, c.hinge_axis), g)
        np.add.at(grad, (c.hinge_j, c.hinge_axis), -g)
    if len(c.stack_i):
        d = p[c.stack_i] - p[c.stack_j]
        val += float(np.sum(d * d))
        np.add.at(grad, c.stack_i, 2.0 * d)
        np.add.at(grad, c.stack_j, -2.0 * d)
    if len(c.pair_a):
        d = p[c.pair_a] - p[c.pair_b]
        depth = c.pair_min - np.abs(d)  # (P, 2): overlap along each axis
        active = (depth[:, 0] > 0) & (depth[:, 1] > 0)
        if active.any():
            # Push apart along the axis of least penetration: the cheapest way out.
            axis = np.argmin(depth, axis=1)
            rows = np.nonzero(active)[0]
            k = axis[rows]
            dep = depth[rows, k]
            val += float(dep @ dep)
            sign = np.where(d[rows, k] >= 0, 1.0, -1.0)
            g = -2.0 * dep * sign
            np.add.at(grad, (c.pair_a[rows], k), g)
            np.add.at(grad, (c.pair_b[rows], k), -g)
    return val, grad


def optimise(
    c: Constraints,
    sizes: np.ndarray,
    half_extent: np.ndarray,
    start: np.ndarray,
    target: np.ndarray,
) -> np.ndarray:
    """Returns positions minimising distance to `target` plus rising rule penalties, from `start`."""
    limit = np.maximum(half_extent - sizes / 2.0 - INSET, 0.0)
    bounds = list(zip((-limit).ravel(), limit.ravel()))
    x = np.clip(start, -limit, limit).ravel()
    t = target.ravel()
    n = start.shape

    for mu in PENALTY_STEPS:
        def f(v: np.ndarray, mu: float = mu) -> tuple[float, np.ndarray]:
            p = v.reshape(n)
            pen, g = violation(c, p)
            d = v - t
            return float(d @ d) + mu * pen, 2.0 * d + mu * g.ravel()

        x = minimize(f, x, jac=True, method="L-BFGS-B", bounds=bounds, options={"maxiter": MAX_ITER}).x
    return x.reshape(n)


def keeps_rules(domain: Domain, categories: list[str], sizes: np.ndarray, xy: np.ndarray) -> bool:
    """Returns whether the layout is functional, collision-free and inside the workspace."""
    scene = Scene(
        "check",
        [SceneObject(c, float(s[0]), float(s[1]), float(p[0]), float(p[1])) for c, s, p in zip(categories, sizes, xy)],
    )
    return is_functional(scene, domain) and not has_collision(scene, domain) and not out_of_workspace(scene, domain)


def repaired_start(c: Constraints, xy: np.ndarray) -> np.ndarray:
    """Returns xy with each object on the wrong side of its anchor mirrored across the anchor.

    A VLM that ignores handedness draws the mirror image of the wanted setting; mirroring the
    offending objects keeps their distances to the anchor (the VLM's diversity) and saves the
    optimiser from pushing a fork through the plate.
    """
    out = xy.copy()
    for i, j, axis, sign in zip(c.hinge_i, c.hinge_j, c.hinge_axis, c.hinge_sign):
        if sign * (out[i, axis] - out[j, axis]) <= 0:
            out[i, axis] = 2.0 * out[j, axis] - out[i, axis]
    for i, j in zip(c.stack_i, c.stack_j):
        out[i] = out[j]
    return out


def _placement_order(domain: Domain, categories: list[str], shuffle: np.ndarray | None = None) -> list[int]:
    """Returns the indices with every rule's anchor before its object (root first).

    `shuffle` (one number per object) perturbs the input order among objects of the same
    depth and anchoring, e.g. which of the knife and the saucer stands nearer the plate.
    """
    present = set(categories)
    rules = [r for r in domain.rules if r.object in present and r.anchor in present and r.object != r.anchor]
    depth = {c: 0 for c in present}
    for _ in range(len(present)):  # longest-path depths; a cycle just stops deepening
        changed = False
        for r in rules:
            if depth[r.object] < depth[r.anchor] + 1 and depth[r.anchor] < len(present):
                depth[r.object] = depth[r.anchor] + 1
                changed = True
        if not changed:
            break
    # Among the roots, the one that anchors the most rules comes first (the plate, the keyboard).
    anchored = {c: sum(r.anchor == c for r in rules) for c in present}
    rank = np.arange(len(categories), dtype=float) + (shuffle if shuffle is not None else 0.0)
    return sorted(range(len(categories)), key=lambda i: (depth[categories[i]], -anchored[categories[i]], rank[i], i))


def _side_area(domain: Domain, categories: list[str], sizes: np.ndarray, root: str) -> tuple[float, float]:
    """Returns the footprint areas (m^2) that side rules send left and right of the root."""
    left = right = 0.0
    for i, c in enumerate(categories):
        for rule in domain.rules:
            if rule.object == c and rule.anchor == root and rule.is_side:
                area = float(sizes[i, 0] * sizes[i, 1])
                if rule.direction(domain.handedness)[1] > 0:
                    right += area
                else:
                    left += area
                break
    return left, right


# How far a sampled canonical arrangement strays from the template, per unit temperature: the
# root's shift (m, std), the extra gap to the neighbour (m, uniform up to), the offset along the
# other axis (m, std), and the rank noise that reorders objects of one depth (std, in places).
SPREAD_ROOT = 0.03
SPREAD_GAP = 0.04
SPREAD_OFFSET = 0.02
SPREAD_ORDER = 1.0


def canonical_layout(domain: Domain, categories: list[str], sizes: np.ndarray, step: float = 0.01,
                     rng: np.random.Generator | None = None, temperature: float = 0.0) -> np.ndarray:
    """Returns the reasoner's canonical arrangement, greedily: the root object near the centre
    (shifted towards the emptier side), then each object, anchors first, at the free grid point
    nearest its ideal spot (the next column outward on its side, the next row behind or in
    front, on its support) that keeps its rules to the objects already placed.

    At temperature 0 (or without `rng`) it is the template: the same objects with the same
    sizes give the same layout. Above 0, the choices a writer of such a layout makes (the
    root's place, the gaps, the offsets, the order within a column) are drawn from `rng`
    with the spreads `SPREAD_*` times the temperature.
    """
    n = len(categories)
    t = float(temperature) if rng is not None else 0.0

    half = np.array([domain.workspace.width, domain.workspace.height]) / 2.0
    limit = np.maximum(half - sizes / 2.0 - INSET, 0.0)
    xy = np.zeros((n, 2))
    order = _placement_order(domain, categories, rng.normal(0.0, SPREAD_ORDER * t, n) if t > 0 else None)
    root = order[0]
    left, right = _side_area(domain, categories, sizes, categories[root])
    behind = max([sizes[i, 1] for i in range(n) for r in domain.rules
                  if r.is_behind and r.object == categories[i] and r.anchor == categories[root]] or [0.0])
    # Shift the root away from the side that needs more room, and forward when things go behind it.
    centre = np.array([(left - right) / (2.0 * domain.workspace.height), -behind / 2.0])
    if t > 0:
        centre += rng.normal(0.0, SPREAD_ROOT * t, 2)
    xy[root] = np.clip(centre, -limit[root], limit[root])
    placed = [root]
    stacked = {(c, s) for c, s in domain.stacking.items()}
    edge: dict[tuple[int, int, float], float] = {}  # (anchor, axis, sign) -> reach so far
    for i in order[1:]:
        cat = categories[i]
        rules = [(r, next(j for j in placed if categories[j] == r.anchor)) for r in domain.rules
                 if r.object == cat and any(categories[j] == r.anchor for j in placed)]
        support = [a for r, a in rules if r.is_stacked]
        if support:
            xy[i] = xy[support[0]]
            placed.append(i)
            continue
        # The template's gap and offset, or a sampled arrangement's own.
        gap, offset = RULE_GAP, 0.0
        if t > 0:
            gap, offset = RULE_GAP + rng.uniform(0.0, SPREAD_GAP * t), rng.normal(0.0, SPREAD_OFFSET * t)
        if rules:
            # The next free column (side) or row (behind, in front) outward from the anchor.
            first, a = rules[0]
            axis, s = first.direction(domain.handedness)
            key = (a, axis, s)
            ideal = xy[a].copy()
            ideal[axis] = edge.get(key, xy[a, axis] + s * sizes[a, axis] / 2.0) + s * (gap + sizes[i, axis] / 2.0)
            if t > 0:
                ideal[1 - axis] += offset
        else:
            ideal = np.array([xy[root, 0], xy[root, 1] - sizes[root, 1] / 2.0 - gap - sizes[i, 1] / 2.0])
            if t > 0:
                ideal[0] += offset
        gx = np.arange(-limit[i, 0], limit[i, 0] + 1e-9, step)
        gy = np.arange(-limit[i, 1], limit[i, 1] + 1e-9, step)
        cand = np.stack(np.meshgrid(gx, gy), axis=-1).reshape(-1, 2)
        ok = np.ones(len(cand), dtype=bool)
        for rule, b in rules:
            r_axis, r_s = rule.direction(domain.handedness)
            ok &= r_s * (cand[:, r_axis] - xy[b, r_axis]) >= sizes[b, r_axis] / 2.0 + RULE_GAP
        for j in placed:
            if (cat, categories[j]) in stacked or (categories[j], cat) in stacked:
                continue
            need = (sizes[i] + sizes[j]) / 2.0 + CLEARANCE
            ok &= np.any(np.abs(cand - xy[j]) >= need, axis=1)
        if ok.any():
            free = cand[ok]
            xy[i] = free[np.argmin(np.sum((free - ideal) ** 2, axis=1))]
        else:
            xy[i] = np.clip(ideal, -limit[i], limit[i])  # the optimiser gets to untangle it
        if rules:
            reach = xy[i, axis] + s * sizes[i, axis] / 2.0
            edge[key] = reach if key not in edge else (max if s > 0 else min)(edge[key], reach)
        placed.append(i)
    return xy


def place(
    domain: Domain,
    categories: list[str],
    sizes: np.ndarray,
    detected: np.ndarray | None,
    rng: np.random.Generator | None = None,
    temperature: float = 0.0,
) -> tuple[np.ndarray | None, str]:
    """Returns (positions, how) keeping the rules, or (None, why) when no try succeeds.

    Detected positions that already keep the rules are returned as they are. Otherwise: first
    from the detections (wrong-side objects mirrored), staying close to them; then from the
    canonical arrangement, still pulled towards them; then the canonical arrangement itself.
    Without detections, only the canonical arrangement: sampled from `rng` at `temperature`
    when one is given (see canonical_layout), with the template as the last try.
    """
    sizes = np.asarray(sizes, dtype=float).reshape(-1, 2)
    with _LIMIT_LOCK, _THREADPOOLS.limit(limits=1, user_api="blas"):
        return _place(domain, categories, sizes, detected, rng, temperature)


def _place(domain: Domain, categories: list[str], sizes: np.ndarray, detected: np.ndarray | None,
           rng: np.random.Generator | None, temperature: float) -> tuple[np.ndarray | None, str]:
    if detected is not None and keeps_rules(domain, categories, sizes, np.round(detected, 4)):
        return np.asarray(detected, dtype=float), "unchanged"  # already fine: nothing to repair
    c = build_constraints(domain, categories, sizes)
    half = np.array([domain.workspace.width, domain.workspace.height]) / 2.0
    if detected is not None:
        repaired = repaired_start(c, np.asarray(detected, dtype=float))
        xy = optimise(c, sizes, half, repaired, repaired)
        if keeps_rules(domain, categories, sizes, np.round(xy, 4)):
            return xy, "detected"
    # The canonical arrangement is only built when the detections do not lead anywhere.
    canonical = canonical_layout(domain, categories, sizes)
    tries = [("canonical start", canonical, repaired)] if detected is not None else []
    if detected is None and rng is not None and temperature > 0:
        sampled = canonical_layout(domain, categories, sizes, rng=rng, temperature=temperature)
        tries.append(("sampled", sampled, sampled))
    tries.append(("canonical", canonical, canonical))
    for how, start, target in tries:
        xy = optimise(c, sizes, half, start, target)
        if keeps_rules(domain, categories, sizes, np.round(xy, 4)):
            return xy, how
    return None, "no functional layout without overlaps fits in the workspace"
