"""The report's section on what refinement repairs (issue 29): per domain and functional rule,
how often the VLM's layouts as detected (the refine stage's input) keep the rule, and what share
of the broken ones the LLM's refinement repairs. The procedural VLM reads no rule, so this is
the LLM's contribution measured, not built in. Read from reports/domains/D/refine.json
(`rules`, written by `lvdiffusor.llm.batch.rule_keeping`)."""

from __future__ import annotations

from typing import Mapping, Sequence

from lvdiffusor.reporting.tables import markdown_table


def _share(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f}"


def _rate(v) -> str:
    """Returns an error rate as the report states it: a number, or a range (askew_deg: 12-40)."""
    return f"{v:g}" if isinstance(v, (int, float)) else "-".join(f"{float(x):g}" for x in v)


def rule_rows(rules: Mapping[str, Mapping]) -> list[list[str]]:
    """Returns one table row per rule: its label, the scenes it applies to as detected, the share
    that keep it, the accepted scenes that broke it and the share refinement repaired, and the
    share of refined scenes that keep it."""
    rows = []
    for label, r in rules.items():
        if not r.get("detected_scenes"):
            continue  # no detected scene has both of its objects
        rows.append([f"`{label}`", str(r["detected_scenes"]), _share(r.get("detected_kept")), str(r.get("broken", 0)),
                     _share(r.get("repaired")), _share(r.get("refined_kept"))])
    return rows


def refinement_section(refines: Sequence[tuple[str, Mapping | None]], rates: Mapping[str, float] | None) -> list[str]:
    """Returns the section's Markdown lines from (domain title, refine.json or None) pairs and the
    VLM's error rates (conf/vlm/procedural.yaml `errors`, stated beside the table)."""
    lines = ["## What refinement repairs", ""]
    lines.append(
        "The procedural VLM lays out its photos by its own conventions (`conf/vlm/conventions/photos.yaml`: "
        "etiquette and ergonomics guides and photo collections, never the project's rules), "
        "and makes a real VLM's mistakes at the rates it is given"
        + (" (" + ", ".join(f"{k} {_rate(v)}" for k, v in rates.items()) + ")" if rates else "")
        + ". So its layouts keep each functional rule only as often as its photos do. Per rule: the detected "
        "scenes that have both of its objects, the share of them that keep it (*as detected*, what refinement is "
        "given), the accepted scenes that broke it and the share of those the LLM's refinement repaired, and the "
        "share of refined scenes that keep it. The last column is what the dataset `full` trains on, and the "
        "first share is about what `no_llm` trains on. The orientation rules (`_aligned`, `_parallel_to_`, "
        "`_faces_`: yaws within their tolerance) follow the position rules in each table; they are not part of "
        "the functional accuracy."
    )
    lines.append("")
    for title, refine in refines:
        if refine is None or "rules" not in refine:
            lines += [f"**{title}**: refine.json is missing or has no `rules` table (rerun stage refine).", ""]
            continue
        lines.append(
            f"**{title}**: every rule kept in {_share(refine.get('detected_functional_accuracy'))} of the detected scenes "
            f"and {_share(refine.get('functional_accuracy'))} of the refined ones; {refine.get('rejected', 0)} of "
            f"{refine.get('scenes_in', 0)} scenes rejected."
        )
        lines.append("")
        lines.append(markdown_table(
            ["rule", "scenes", "kept as detected", "broken (accepted)", "repaired", "kept after refinement"],
            rule_rows(refine["rules"]) + rule_rows(refine.get("orientation_rules") or {})))
    return lines
