"""Putting the seeds together: mean and 95% interval of every score, paired tests of ours against
every other method, and the marginal divergences with their sensitivity to the density estimate.

- Interval: the mean over seeds of each seed's score, and the half-width of the Student-t 95%
  interval of that mean (None with a single seed). With the default 3 seeds t = 4.30, so an
  interval is wide unless the seeds agree: that is the point.
- Paired test: per test scene, each method's score averaged over the seeds; scipy's Wilcoxon
  signed-rank test (two-sided) of every method against every other over the scenes, with the
  wins (lower), losses and ties. A claim "A beats B" holds only where p < ALPHA and A wins more
  scenes than it loses.
- Divergences: KL(test || generated) and Jensen-Shannon of the relative position of each of the
  domain's category pairs (lvdiffusor.evaluation.metrics.marginal_divergences), per seed; and a
  sensitivity table on the goals of all seeds pooled, over the probability floor (KL only) and
  the kernel's std floor, so that a ranking which flips with the floor is seen to flip.
- Orientation (issue 31), of the raw goals as poses (lvdiffusor.evaluation.orientation): the
  SE(2) coverage (interval over seeds), the yaw error of the closest goal per category and over
  all objects whose symmetry is not full (the seeds pooled), and KL/JS of each pair's relative
  yaw per seed. Position-only coverage stays the paper's score and the headline.
- Raw and treated: all of the above scores the goals as each method emits them (raw). Each
  method's "treated" block scores its goals after the common collision treatment, the executor's
  goal repair (lvdiffusor.evaluation.treatment): coverage, single-goal distance and the rates.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np
from scipy import stats

from lvdiffusor.domains import Domain
from lvdiffusor.evaluation.metrics import (
    KLConfig,
    goal_scenes,
    js_divergence,
    kde_on_grid,
    kl_divergence,
    MetricError,
    marginal_divergences,
    pair_name,
    relative_grid,
    relative_positions,
)
from lvdiffusor.evaluation.orientation import (
    LAMBDA,
    WITHIN_DEG,
    closest_goal_yaw_errors,
    merge_errors,
    orientation_summary,
    pair_period,
    relative_yaw_divergences,
    relative_yaws,
    se2_coverage_score,
)
from lvdiffusor.evaluation.scoring import RATES, MethodScores, layout_rates
from lvdiffusor.scene import Scene

ALPHA = 0.05
REFERENCE = "ours"
SENSITIVITY_FLOORS = (1e-4, 1e-6, 1e-9)
SENSITIVITY_MIN_STDS = (0.002, 0.005, 0.01)

Goals = Mapping[str, Sequence[np.ndarray]]  # method -> per scene K x N x 3 poses


def interval(values: Sequence[float]) -> dict:
    """Returns {"mean", "ci95", "seeds"}: the mean of per-seed values and its t-interval half-width."""
    v = np.asarray([float(x) for x in values], dtype=np.float64)
    n = len(v)
    half = None
    if n > 1:
        half = float(stats.t.ppf(0.975, n - 1) * v.std(ddof=1) / math.sqrt(n))
    return {"mean": float(v.mean()), "ci95": half, "seeds": [float(x) for x in v]}


def paired_test(a: Sequence[float], b: Sequence[float]) -> dict:
    """Returns the Wilcoxon signed-rank test of per-scene scores (lower is better) of a against b:
    p (two-sided), wins (a lower), losses, ties, the mean difference a - b and whether p < ALPHA."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    diff = a - b
    wins, losses = int((diff < 0).sum()), int((diff > 0).sum())
    if wins + losses == 0:
        p = 1.0
    else:
        with warnings.catch_warnings():  # scipy warns on ties and small samples; p is still defined
            warnings.simplefilter("ignore")
            p = float(stats.wilcoxon(a, b, zero_method="wilcox", alternative="two-sided").pvalue)
    return {"p": p, "wins": wins, "losses": losses, "ties": int(len(diff) - wins - losses),
            "mean_difference": float(diff.mean()), "significant": bool(p < ALPHA)}


def beats(test: Mapping) -> bool:
    """Returns whether a paired test says its first method is better: significant, and more wins than losses."""
    return bool(test["significant"] and test["wins"] > test["losses"])


def _pair_offsets(layouts: Sequence[Scene], domain: Domain) -> dict[str, np.ndarray]:
    return {pair_name(a, b): relative_positions(layouts, a, b) for a, b in domain.kl_pairs}


def _pair_periods(domain: Domain) -> dict[str, float]:
    """Returns the period of each kl_pairs pair's relative yaw (orientation.pair_period), leaving
    out the pairs with a round object, whose relative yaw means nothing."""
    periods = {pair_name(a, b): pair_period(domain, a, b) for a, b in domain.kl_pairs}
    return {pair: period for pair, period in periods.items() if period is not None}


def _pair_turns(layouts: Sequence[Scene], domain: Domain) -> dict[str, np.ndarray]:
    """Returns each pair of _pair_periods' relative yaws over the layouts (orientation.relative_yaws)."""
    periods = _pair_periods(domain)
    return {pair_name(a, b): relative_yaws(layouts, a, b, domain) for a, b in domain.kl_pairs
            if pair_name(a, b) in periods}


def orientation_scores(scenes: Sequence[Scene], goals: Sequence[Sequence[np.ndarray]], domain: Domain,
                       test_turns: Mapping[str, np.ndarray], cfg: KLConfig) -> dict:
    """Returns one method's orientation block over its seeds (`goals`: per seed, per scene K x N x 3
    poses): "se2_coverage" (interval over the seeds of the mean over scenes, m^2, with its
    "lambda"), "yaw" ({"all": ..., category: ...}: objects, median_deg and the share within
    WITHIN_DEG of the closest goal in SE(2), the seeds pooled) and "kl"/"js" of each pair's
    relative yaw against the test layouts' (an interval per pair, None where a seed has too few)."""
    se2 = [np.mean([se2_coverage_score(s, g[..., :2], g[..., 2], domain) for s, g in zip(scenes, per_seed)])
           for per_seed in goals]
    errors = merge_errors([closest_goal_yaw_errors(s, g[..., :2], g[..., 2], domain)
                           for per_seed in goals for s, g in zip(scenes, per_seed)])
    pooled = orientation_summary({"all": [e for errs in errors.values() for e in errs]}, WITHIN_DEG)
    out: dict = {"se2_coverage": {**interval(se2), "lambda": LAMBDA},
                 "yaw": {**pooled, **orientation_summary(errors, WITHIN_DEG)}, "kl": {}, "js": {}}
    periods = _pair_periods(domain)
    per_seed_turns = [_pair_turns(_layouts(scenes, per_seed), domain) for per_seed in goals]
    for pair, test in test_turns.items():
        values = [relative_yaw_divergences(test, turns[pair], periods[pair], cfg.yaw_bins,
                                           math.radians(cfg.yaw_std_deg), cfg.floor) for turns in per_seed_turns]
        for div in ("kl", "js"):
            seeds = [v[div] for v in values]
            out[div][pair] = None if any(v is None for v in seeds) else interval(seeds)
    return out


def _layouts(scenes: Sequence[Scene], goals: Sequence[np.ndarray]) -> list[Scene]:
    return [g for s, xy in zip(scenes, goals) for g in goal_scenes(s, xy)]


def sensitivity(test: Mapping[str, np.ndarray], generated: Mapping[str, Mapping[str, np.ndarray]],
                domain: Domain, cfg: KLConfig) -> dict:
    """Returns {"kl": {setting: {method: {pair: value}}}, "js": {...}} over the floors and kernel std floors.

    `test` holds the test set's offsets per pair, `generated` each method's (pooled over seeds).
    A setting is named "floor=F,min_std=S" (KL) or "min_std=S" (JS).
    """
    grid = relative_grid(domain, cfg.grid_size)
    out: dict = {"kl": {}, "js": {}}
    for min_std in SENSITIVITY_MIN_STDS:
        raw = replace(cfg, min_std=min_std, floor=0.0)
        p = {pair: kde_on_grid(o, grid, raw) if len(o) >= 3 else None for pair, o in test.items()}
        q = {m: {pair: kde_on_grid(o, grid, raw) if len(o) >= 3 else None for pair, o in offs.items()}
             for m, offs in generated.items()}  # None: too few offsets, or a density vanishing on the grid
        out["js"][f"min_std={min_std:g}"] = {
            m: {pair: None if p[pair] is None or q[m][pair] is None else js_divergence(p[pair], q[m][pair])
                for pair in p} for m in q}
        for floor in SENSITIVITY_FLOORS:
            def floored(d):
                d = d + floor
                return d / d.sum()
            out["kl"][f"floor={floor:g},min_std={min_std:g}"] = {
                m: {pair: None if p[pair] is None or q[m][pair] is None
                    else kl_divergence(floored(p[pair]), floored(q[m][pair])) for pair in p} for m in q}
    return out


def robust_ranking(table: Mapping[str, Mapping[str, Mapping[str, float | None]]], pair: str) -> bool | None:
    """Returns whether ours has the lowest value of `pair` under every setting of a sensitivity
    table (None when undefined under some setting)."""
    verdicts = []
    for values in table.values():
        ours = values.get(REFERENCE, {}).get(pair)
        others = [v.get(pair) for m, v in values.items() if m != REFERENCE]
        if ours is None or any(o is None for o in others):
            return None
        verdicts.append(all(ours <= o for o in others))
    return all(verdicts) if verdicts else None


def aggregate_treated(raw: Sequence[MethodScores], treated: Sequence[MethodScores]) -> dict:
    """Returns a method's "treated" block over its seeds: the scores of its goals after the common
    collision treatment (lvdiffusor.evaluation.treatment), beside the raw ones of the same seeds.

    {"coverage", "goal_distance"} (interval and scene_std, as the raw keys), the RATES (intervals),
    "repair_s_per_goal", the repair's counters per seed averaged ("goals", "goals_repaired",
    "repair_failed", "mean_repair_m"), and "coverage_vs_raw": the paired test of the per-scene
    coverage treated against raw (lower is a win for the treated goals; p 1 where nothing moved).
    """
    def per_scene(runs: Sequence[MethodScores]) -> np.ndarray:
        return np.mean([r.coverage for r in runs], axis=0)

    return {
        "coverage": {**interval([np.mean(r.coverage) for r in treated]), "scene_std": float(np.std(per_scene(treated)))},
        "goal_distance": {**interval([np.mean(r.goal_distance) for r in treated]),
                          "scene_std": float(np.std(np.mean([r.goal_distance for r in treated], axis=0)))},
        **{rate: interval([r.rates[rate] for r in treated]) for rate in RATES},
        "repair_s_per_goal": float(np.mean([r.time_per_goal_s for r in treated])),
        **{k: float(np.mean([r.extras[k] for r in treated])) for k in TREATMENT_COUNTERS},
        "coverage_vs_raw": paired_test(per_scene(treated), per_scene(raw)),
    }


TREATMENT_COUNTERS = ("goals", "goals_repaired", "repair_failed", "mean_repair_m")


def aggregate_test_set(scenes: Sequence[Scene], domain: Domain, scores: Mapping[int, Mapping[str, MethodScores]],
                       goals: Mapping[int, Goals], kl_cfg: KLConfig,
                       treated: Mapping[int, Mapping[str, MethodScores]] | None = None) -> dict:
    """Returns the metrics of one test set over the seeds (the keys of `scores` and `goals`).

    A method is aggregated over the seeds it was evaluated with (the ablations may have fewer,
    lvdiffusor.config.variant_seeds); `seeds` names them. The paired tests compare per-scene means
    over each method's own seeds. Every score at a method's top level is of its raw goals (as the
    method emits them); `treated` (lvdiffusor.evaluation.treatment.treated_scores per seed, for
    every seed and method of `scores`) adds each method's "treated" block (aggregate_treated), and
    the test set's "scored_goals" says which goals each part scores."""
    all_seeds = sorted(scores)
    methods = list(dict.fromkeys(k for s in all_seeds for k in scores[s]))
    seeds_of = {key: [s for s in all_seeds if key in scores[s]] for key in methods}
    test_offsets = _pair_offsets(scenes, domain)
    test_turns = _pair_turns(scenes, domain)
    per_method, pooled = {}, {}
    for key in methods:
        seeds = seeds_of[key]
        runs = [scores[s][key] for s in seeds]
        layouts = {s: _layouts(scenes, goals[s][key]) for s in seeds}
        per_seed_div = [{pair: marginal_divergences(test_offsets[pair], o, domain, kl_cfg)
                         for pair, o in _pair_offsets(layouts[s], domain).items()} for s in seeds]
        pooled[key] = _pair_offsets([g for s in seeds for g in layouts[s]], domain)
        m = {
            "seeds": seeds,
            "coverage": {**interval([np.mean(r.coverage) for r in runs]),
                         "scene_std": float(np.std(np.mean([r.coverage for r in runs], axis=0)))},
            "goal_distance": {**interval([np.mean(r.goal_distance) for r in runs]),
                              "scene_std": float(np.std(np.mean([r.goal_distance for r in runs], axis=0)))},
            **{rate: interval([r.rates[rate] for r in runs]) for rate in RATES},
            "time_per_goal_s": float(np.mean([r.time_per_goal_s for r in runs])),
            "extras": {k: float(np.mean([r.extras.get(k, 0.0) for r in runs]))
                       for k in sorted({k for r in runs for k in r.extras})},
        }
        for div in ("kl", "js"):
            m[div] = {}
            for pair in test_offsets:
                values = [d[pair][div] for d in per_seed_div]
                m[div][pair] = None if any(v is None for v in values) else interval(values)
        m["orientation"] = orientation_scores(scenes, [goals[s][key] for s in seeds], domain, test_turns, kl_cfg)
        if treated is not None:
            missing = [s for s in seeds if key not in treated.get(s, {})]
            if missing:
                raise MetricError(f"method {key}: no treated scores for seeds {missing}")
            m["treated"] = aggregate_treated(runs, [treated[s][key] for s in seeds])
        per_method[key] = m
    per_scene = {key: {f: np.mean([getattr(scores[s][key], f) for s in seeds_of[key]], axis=0)
                       for f in ("coverage", "goal_distance")} for key in methods}
    for key in methods:  # every ordered pair: `vs[other]` tests key against other (key lower = a win)
        per_method[key]["vs"] = {other: {f: paired_test(per_scene[key][f], per_scene[other][f]) for f in per_scene[key]}
                                 for other in methods if other != key}
    return {
        "num_scenes": len(scenes),
        "scene_ids": [s.id for s in scenes],
        "reference": layout_rates(list(scenes), domain),
        "scored_goals": {"raw": "every score at a method's top level: its goals as the method emits them",
                         **({"treated": "a method's 'treated' block: its goals after the executor's goal repair "
                                        "(lvdiffusor.evaluation.treatment)"} if treated is not None else {})},
        "methods": per_method,
        "per_scene": {key: {f: v.tolist() for f, v in per.items()} for key, per in per_scene.items()},
        "sensitivity": sensitivity(test_offsets, pooled, domain, kl_cfg),
    }
