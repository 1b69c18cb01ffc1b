"""The paper's claims and our own targets, as a table of checks against the measurements.

Each `ClaimSpec` is one statement and one function that reads the aggregated metrics of every
domain on one test set (reports/domains/D/metrics.json, `test_sets.<name>`) and says whether it holds,
with the numbers that decide it. A comparison "A beats B" holds in a domain only where the
paired Wilcoxon test of the per-scene coverage is significant (p < 0.05) and A wins more scenes
than it loses (lvdiffusor.evaluation.aggregate.beats); a difference of means is not enough.
A claim holds when it holds in every domain, fails when it fails in one, and cannot be checked
when a domain or a method is missing.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from lvdiffusor.evaluation.aggregate import beats, robust_ranking
from lvdiffusor.names import DINNER, OFFICE, TABLE_ONE_DOMAIN

Verdict = tuple[bool | None, str]
TestSetMetrics = Mapping[str, Mapping]  # domain -> metrics.json's test_sets.<name>


@dataclass(frozen=True)
class Claim:
    """One claim checked on one test set."""

    key: str
    text: str
    source: str  # "paper" (a statement of the paper) or "target" (our own bar)
    test_set: str
    holds: bool | None  # None: cannot be checked (results missing)
    evidence: str


@dataclass(frozen=True)
class ClaimSpec:
    key: str
    text: str
    source: str
    check: Callable[[TestSetMetrics], Verdict]


def _cov(m: Mapping, key: str) -> str:
    c = m[key]["coverage"]
    ci = c.get("ci95")
    return f"{c['mean']:.4f}" + ("" if ci is None else f" ± {ci:.4f}")


def _test(m: Mapping, a: str, b: str) -> str:
    t = m[a]["vs"][b]["coverage"]
    return f"{t['wins']}/{t['wins'] + t['losses'] + t['ties']} scenes, p = {t['p']:.3g}"


def _beats(m: Mapping, a: str, b: str) -> Verdict:
    if a not in m or b not in m:
        return None, f"{a if a not in m else b} is missing"
    return beats(m[a]["vs"][b]["coverage"]), f"{a} {_cov(m, a)} vs {b} {_cov(m, b)} ({a} better in {_test(m, a, b)})"


def per_domain(check: Callable[[Mapping], Verdict]) -> Callable[[TestSetMetrics], Verdict]:
    """Returns a check over all domains from a check of one domain's methods."""

    def run(results: TestSetMetrics) -> Verdict:
        verdicts, notes = [], []
        for domain, t in results.items():
            ok, note = check(t["methods"])
            verdicts.append(ok)
            notes.append(f"{domain}: {'yes' if ok else 'no' if ok is not None else 'n/a'} ({note})")
        return combine(verdicts), "; ".join(notes) or "no domain evaluated"

    return run


def combine(verdicts: Sequence[bool | None]) -> bool | None:
    """Returns False if any verdict fails, True if all hold, None if one is missing or there are none."""
    if any(v is False for v in verdicts):
        return False
    if not verdicts or any(v is None for v in verdicts):
        return None
    return True


def _both(*parts: Verdict) -> Verdict:
    return combine([p[0] for p in parts]), "; ".join(p[1] for p in parts)


def _rand_worst(m: Mapping) -> Verdict:
    if "rand_no_coll" not in m:
        return None, "rand_no_coll is missing"
    means = {k: v["coverage"]["mean"] for k, v in m.items()}
    worst = max(means, key=means.get)
    return worst == "rand_no_coll", f"worst: {worst} {means[worst]:.4f}"


def _left_gap(results: TestSetMetrics) -> Verdict:
    verdicts, notes = [], []
    for scenario in (DINNER, OFFICE):
        gaps = {}
        for hand in ("vanilla", "lefthanded"):
            m = results.get(f"{scenario}_{hand}", {}).get("methods", {})
            if "ours" in m and "dallebot" in m:
                gaps[hand] = (m["dallebot"]["coverage"]["mean"] - m["ours"]["coverage"]["mean"],
                              m["dallebot"]["coverage"]["mean"] / max(m["ours"]["coverage"]["mean"], 1e-12))
        if len(gaps) < 2:
            verdicts.append(None)
            notes.append(f"{scenario}: n/a (a domain is missing)")
            continue
        verdicts.append(gaps["lefthanded"][0] > gaps["vanilla"][0])
        notes.append(f"{scenario}: DALL-E-Bot-style minus ours {gaps['lefthanded'][0]:.4f} left-handed vs "
                     f"{gaps['vanilla'][0]:.4f} vanilla (ratio {gaps['lefthanded'][1]:.2f} vs {gaps['vanilla'][1]:.2f})")
    return combine(verdicts), "; ".join(notes)


def _table_one(results: TestSetMetrics) -> Verdict:
    t = results.get(TABLE_ONE_DOMAIN)
    if t is None:
        return None, f"{TABLE_ONE_DOMAIN} is missing"
    notes, wins, defined = [], 0, 0
    pairs = list(t["methods"].get("ours", {}).get("js", {}))
    for pair in pairs:
        js, kl = robust_ranking(t["sensitivity"]["js"], pair), robust_ranking(t["sensitivity"]["kl"], pair)
        if js is None:
            notes.append(f"{pair}: n/a")
            continue
        defined += 1
        wins += js
        notes.append(f"{pair}: ours lowest JS under every kernel floor: {'yes' if js else 'no'}; "
                     f"lowest KL under every floor: {'yes' if kl else 'no' if kl is not None else 'n/a'}")
    return (wins > defined / 2 if defined else None), "; ".join(notes) or "no pairs"


def _functional(m: Mapping) -> Verdict:
    if "ours" not in m:
        return None, "ours is missing"
    fa = m["ours"]["functional_accuracy"]["mean"]
    return fa >= 0.97, f"{fa:.3f}"


def _placeable(m: Mapping) -> Verdict:
    if "ours" not in m:
        return None, "ours is missing"
    c, o = m["ours"]["collision_rate"]["mean"], m["ours"]["out_of_workspace_rate"]["mean"]
    return c <= 0.05 and o <= 0.01, f"collision {c:.3f}, out of workspace {o:.3f}"


def _guidance(m: Mapping) -> Verdict:
    if "ours" not in m or "ours_unguided" not in m:
        return None, "ours or ours_unguided is missing"
    loses = beats(m["ours_unguided"]["vs"]["ours"]["coverage"])
    c, cu = m["ours"]["collision_rate"]["mean"], m["ours_unguided"]["collision_rate"]["mean"]
    return (not loses and c < cu), (f"coverage {_cov(m, 'ours')} vs unguided {_cov(m, 'ours_unguided')} "
                                    f"(unguided better in {_test(m, 'ours_unguided', 'ours')}); collisions {c:.3f} vs {cu:.3f}")


CLAIMS: tuple[ClaimSpec, ...] = (
    ClaimSpec("beats_baselines", "Ours has a lower coverage score than Rand-No-Coll and DALL-E-Bot in all four domains.",
              "paper", per_domain(lambda m: _both(_beats(m, "ours", "dallebot"), _beats(m, "ours", "rand_no_coll")))),
    ClaimSpec("ablations_below_ours", "Both ablations (w/o LLM, w/o VLM) score worse than ours.",
              "paper", per_domain(lambda m: _both(_beats(m, "ours", "ours_no_llm"), _beats(m, "ours", "ours_no_vlm")))),
    ClaimSpec("ablations_below_dallebot", "Both ablations fall below DALL-E-Bot.",
              "paper", per_domain(lambda m: _both(_beats(m, "dallebot", "ours_no_llm"), _beats(m, "dallebot", "ours_no_vlm")))),
    ClaimSpec("rand_worst", "Rand-No-Coll is the worst method.", "paper", per_domain(_rand_worst)),
    ClaimSpec("left_gap", "Ours' advantage over DALL-E-Bot is larger in the left-handed domains than in the vanilla ones.",
              "paper", _left_gap),
    ClaimSpec("table_one", "Table I: on DinnerTable (Left-handed) ours has the lowest marginal divergence in most pairs.",
              "paper", _table_one),
    ClaimSpec("beats_lookup",
              "Ours beats Lookup, the nearest training layouts: the model adds something over a table of its data.",
              "target", per_domain(lambda m: _beats(m, "ours", "lookup"))),
    ClaimSpec("guidance_wins", "Collision guidance costs no coverage and removes collisions (ours vs ours unguided).",
              "target", per_domain(_guidance)),
    ClaimSpec("functional", "Ours keeps every functional rule in at least 97% of its goals.", "target", per_domain(_functional)),
    ClaimSpec("placeable", "Ours' raw goals collide in at most 5% and leave the workspace in at most 1% of layouts.",
              "target", per_domain(_placeable)),
)


def check_claims(results: Mapping[str, Mapping], test_sets: Sequence[str]) -> list[Claim]:
    """Returns every claim checked on every test set. `results` maps a domain to its metrics.json."""
    out = []
    for name in test_sets:
        per = {d: m["test_sets"][name] for d, m in results.items() if name in m.get("test_sets", {})}
        for spec in CLAIMS:
            holds, evidence = spec.check(per)
            out.append(Claim(spec.key, spec.text, spec.source, name, holds, evidence))
    return out
