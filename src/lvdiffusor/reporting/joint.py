"""The report's section on one model for many functions (issue 32), from each domain's metrics.json.

Two questions, each answered by the criteria the issue states, on both test sets:

- Does one joint model do what the per-domain models do? Its coverage beside ours (the per-domain
  `full` model), "within" where its mean is at most ours' mean plus ours' 95% interval (or below),
  and the paired Wilcoxon test of the two on the same scenes.
- Does it compose a function it never saw? On each held-out domain: the joint model trained without
  it, its functional accuracy (the bar: at least COMPOSED_BAR of the goals keep every rule), its test
  against Rand-No-Coll and against the dedicated model, beside the joint model that saw the domain
  and the hand-made reference (the mirror domain's model, its goals mirrored in x).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from lvdiffusor.names import OURS, RAND_NO_COLL, TEST_SETS, label
from lvdiffusor.reporting.claims import outcome
from lvdiffusor.reporting.tables import interval_text, markdown_table

JOINT, COMPOSED, MIRRORED = "ours_joint", "ours_composed", "mirrored"
COMPOSED_BAR = 0.90  # the bar: the held-out composition keeps the rules in 90% of its goals


def _test_text(t: Mapping | None, first: str, second: str) -> str:
    """Returns a paired test's result in words: who is closer in how many scenes, p, and the verdict."""
    if t is None:
        return "n/a"
    n = t["wins"] + t["losses"] + t["ties"]
    verdict = {"win": f"**{first} better**", "loss": f"**{second} better**", "tie": "a tie"}[outcome(t)]
    return f"{first} closer in {t['wins']}/{n}, p {t['p']:.2g}: {verdict}"


def within(joint: Mapping[str, Any], ours: Mapping[str, Any]) -> bool:
    """Returns whether a mean coverage lies within ours' 95% interval or below it (lower is better)."""
    return joint["mean"] <= ours["mean"] + (ours.get("ci95") or 0.0)


def joint_rows(results: Sequence[Any], test_set: str) -> tuple[list[list[str]], list[bool]]:
    """Returns the rows of the joint-against-dedicated table of one test set, and per row whether
    the joint model is within ours' interval."""
    rows, verdicts = [], []
    for r in results:
        t = r.metrics["test_sets"].get(test_set)
        if t is None or JOINT not in t["methods"] or OURS not in t["methods"]:
            continue
        ours, joint = t["methods"][OURS], t["methods"][JOINT]
        ok = within(joint["coverage"], ours["coverage"])
        verdicts.append(ok)
        rows.append([r.title or r.name, interval_text(ours["coverage"]), interval_text(joint["coverage"]),
                     "yes" if ok else "**no**",
                     _test_text(joint["vs"].get(OURS, {}).get("coverage"), "one model", "per-domain"),
                     f"{ours['functional_accuracy']['mean']:.3f} / {joint['functional_accuracy']['mean']:.3f}"])
    return rows, verdicts


def composed_rows(r: Any, test_set: str) -> list[list[str]] | None:
    """Returns the composition table's rows of a held-out domain on one test set (None: not held out)."""
    t = r.metrics["test_sets"].get(test_set)
    if t is None or COMPOSED not in t["methods"]:
        return None
    methods = t["methods"]
    composed = methods[COMPOSED]
    rows = []
    for key in (OURS, JOINT, COMPOSED, MIRRORED, RAND_NO_COLL):
        m = methods.get(key)
        if m is None:
            continue
        test = composed["vs"].get(key, {}).get("coverage") if key != COMPOSED else None
        rows.append([label(key), interval_text(m["coverage"]), f"{m['functional_accuracy']['mean']:.3f}",
                     "" if test is None else _test_text(test, "held out", "this row")])
    return rows


def composed_verdicts(r: Any, test_set: str) -> list[str]:
    """Returns the composition's verdicts on one test set, as measured: the bar on the rules, the test
    against Rand-No-Coll, and the gap to the dedicated model."""
    methods = r.metrics["test_sets"][test_set]["methods"]
    composed = methods[COMPOSED]
    acc = composed["functional_accuracy"]["mean"]
    out = [f"it keeps every rule in {acc:.1%} of its goals, {'at or above' if acc >= COMPOSED_BAR else '**below**'} "
           f"the bar of {COMPOSED_BAR:.0%}"]
    rand = composed["vs"].get(RAND_NO_COLL, {}).get("coverage")
    if rand is not None:
        word = {"win": "beats", "loss": "**loses to**", "tie": "**does not beat**"}[outcome(rand)]
        out.append(f"it {word} {label(RAND_NO_COLL)} (p {rand['p']:.2g})")
    ours = methods.get(OURS)
    if ours is not None:
        gap = composed["coverage"]["mean"] / ours["coverage"]["mean"] if ours["coverage"]["mean"] > 0 else float("nan")
        test = composed["vs"].get(OURS, {}).get("coverage")
        res = "" if test is None else {"win": ", significantly better", "loss": ", significantly worse",
                                       "tie": ", not significantly different"}[outcome(test)]
        out.append(f"its coverage is {gap:.2f}x the dedicated model's{res}"
                   + ("" if test is None else f" (p {test['p']:.2g})"))
    return out


def joint_test_count(results: Sequence[Any]) -> int:
    """Returns the paired tests this section shows (uncorrected, one per cell)."""
    n = 0
    for name in TEST_SETS:
        n += len(joint_rows(results, name)[0])
        for r in results:
            rows = composed_rows(r, name)
            n += 0 if rows is None else len(rows) - 1
    return n


def joint_section(results: Sequence[Any], train_seconds: Mapping[str, float] | None = None) -> list[str]:
    """Returns the report's lines on one model for many functions (empty where no domain scored it)."""
    if not any(JOINT in t["methods"] for r in results for t in r.metrics["test_sets"].values()):
        return []
    out = ["## One model for many functions", "",
           f"{label(JOINT)} is one score network trained once on every domain's `full` train split (stage `joint`), "
           "conditioned on the function (the scenario and the user's hand, params.yaml joint.conditioning) and the "
           "workspace's size, and sampled under each domain's function with the same sampler as ours. Coverage (m², "
           "mean ± 95% interval over seeds); \"within\": its mean is inside the per-domain model's 95% interval or "
           "below it; the paired Wilcoxon test is of the two on the same scenes (uncorrected p); functional accuracy "
           "per-domain / one model.", ""]
    if train_seconds:
        out += ["Training: " + ", ".join(f"{k} {v:.0f} s" for k, v in train_seconds.items()) + " (summed over seeds).", ""]
    for name, what in TEST_SETS.items():
        rows, verdicts = joint_rows(results, name)
        if not rows:
            continue
        out += [f"On {what}: within the interval in {sum(verdicts)} of {len(verdicts)} domains.", "",
                markdown_table(["Domain", "Per-domain (ours)", label(JOINT), "Within", "Paired test",
                                "Functional"], rows), ""]
    held = [r for r in results if any(COMPOSED in t["methods"] for t in r.metrics["test_sets"].values())]
    for r in held:
        out += [f"### A function it never saw: {r.title or r.name}", "",
                f"{label(COMPOSED)} is the joint model trained on every other domain: it has seen each part of this "
                "domain's function (its scenario, its hand) but never the two together. "
                f"{label(MIRRORED)} is a hand-made prior, not a learnt one: the model of the same scenario for the "
                "other hand, its goals mirrored in x (x -> -x, a heading θ -> π - θ).", ""]
        for name, what in TEST_SETS.items():
            rows = composed_rows(r, name)
            if rows is None:
                continue
            out += [f"On {what}: " + "; ".join(composed_verdicts(r, name)) + ".", "",
                    markdown_table(["Method", "Coverage", "Functional", "Paired test of the held-out model"], rows), ""]
    return out


def joint_train_seconds(folder: Any) -> dict[str, float]:
    """Returns the training seconds of each joint model (summed over its seeds) of reports/joint/train/."""
    import json
    from pathlib import Path

    out: dict[str, float] = {}
    for path in sorted(Path(folder).glob("*.json")) if Path(folder).is_dir() else []:
        rec = json.loads(path.read_text(encoding="utf-8"))
        if isinstance(rec, dict) and isinstance(rec.get("seconds"), (int, float)):
            out[str(rec.get("model", path.stem))] = out.get(str(rec.get("model", path.stem)), 0.0) + float(rec["seconds"])
    return out
