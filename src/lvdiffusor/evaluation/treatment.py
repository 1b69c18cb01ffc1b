"""The common collision treatment: every method's goals put through the goal repair before execution.

Ours gets two collision treatments the other methods do not get by themselves: the guidance
projection off overlaps while it samples (lvdiffusor.diffusion.guidance) and the goal repair
before execution (lvdiffusor.sim.goal_repair.repair_goal, applied by stage `execute` when
`sim.repair_goals` is on). The guidance cannot be offered to the others: it acts on the score
model's sampling steps, and DALL-E-Bot-style, Lookup and Rand-No-Coll have no sampling loop to act
on (the ablations and ours unguided do, and their rows show it: the ablations are sampled with it,
ours unguided is the row without it). The repair can be offered to every method: it takes a goal
layout, whoever made it, and returns it unchanged when no two boxes overlap, or else the nearest
layout the rules reasoner's optimiser (lvdiffusor.placement.place) finds without overlaps. It is
the very function the executor applies, so a method's treated goals are the goals a robot would be
asked to place if that method fed the executor; that is why it is the common treatment here, and
not a variant written for the comparison.

What the repair does beyond removing collisions, read from its code: the optimiser it calls keeps
the domain's functional rules as well, so a colliding goal that breaks a rule comes back keeping
every rule. A method's treated functional accuracy therefore credits the repair for its colliding
goals, not the method; the raw rows are the methods' own, and `goals_repaired` says how many goals
the repair changed. A goal the optimiser cannot place (None) is kept as it was, still colliding,
and counted in `repair_failed`, as the executor would execute it.

Treated scores are per seed and per method, as MethodScores: the coverage and single-goal
distance of the treated goals, their rates, the repair's seconds per goal, and its counters.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence

import numpy as np

from lvdiffusor.domains import Domain
from lvdiffusor.evaluation.scoring import MethodScores, score_goals
from lvdiffusor.scene import Scene
from lvdiffusor.sim.goal_repair import repair_goal


def treat_goals(domain: Domain, scenes: Sequence[Scene], goals: Sequence[np.ndarray]) -> tuple[list[np.ndarray], dict]:
    """Returns every goal of `goals` (per scene K x N_i x 3 poses) after the executor's repair, and
    the counters {goals, goals_repaired, repair_failed, mean_repair_m} (mean_repair_m: the mean
    distance an object of a repaired goal moved; 0 when none was). The repair moves centres of
    boxes as the goal turns them; the yaws stay."""
    out, moved, failed, total = [], [], 0, 0
    for scene, per_scene in zip(scenes, goals):
        treated = []
        for goal in np.asarray(per_scene, dtype=np.float64):
            r = repair_goal(domain, scene, goal)
            treated.append(r.goal)
            total += 1
            if r.changed:
                moved.append(r.displacement_m)
            elif r.how != "collision-free":
                failed += 1  # it collides, and the optimiser found no layout: kept as it was
        out.append(np.stack(treated))
    return out, {"goals": float(total), "goals_repaired": float(len(moved)), "repair_failed": float(failed),
                 "mean_repair_m": float(np.mean(moved)) if moved else 0.0}


def treated_scores(domain: Domain, scenes: Sequence[Scene],
                   goals: Mapping[str, Sequence[np.ndarray]]) -> dict[str, MethodScores]:
    """Returns {method: the scores of its goals after treat_goals} for one seed's goals of every method;
    time_per_goal_s is the repair's own time per goal, extras its counters."""
    out = {}
    for key, per_scene in goals.items():
        start = time.perf_counter()
        treated, counters = treat_goals(domain, scenes, per_scene)
        seconds = time.perf_counter() - start
        out[key] = score_goals(scenes, treated, domain, seconds / max(counters["goals"], 1.0), counters)
    return out
