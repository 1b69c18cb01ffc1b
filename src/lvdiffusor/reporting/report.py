"""The final report (reports/README.md), the README's result blocks, and the headline metrics.

Everything here is read from reports/: each domain's metrics.json (stage compare), dataset.json,
detect.json, execution.json and training metrics, and the studies in reports/studies/. Numbers
are never typed: the README's result tables are marked blocks that `write_report` rewrites
(`<!-- report:NAME -->` ... `<!-- /report:NAME -->`), and a test fails when they disagree.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from lvdiffusor.errors import LvdError
from lvdiffusor.evaluation.aggregate import ALPHA, paired_test
from lvdiffusor.io import write_text
from lvdiffusor.names import (
    BENCHMARK,
    ERROR_RATES,
    PAPER_METHODS,
    PIPELINE,
    SCALING,
    TABLE_ONE_DOMAIN,
    TEST_SETS,
    label,
    method_order,
)
from lvdiffusor.paths import DomainReports, ReportFiles
from lvdiffusor.reporting.claims import Claim, check_claims, larger, outcome
from lvdiffusor.reporting.decisions import tuning_sentence
from lvdiffusor.reporting.joint import joint_section, joint_test_count, joint_train_seconds
from lvdiffusor.reporting.figures import BEHIND_RIVAL, coverage_chart
from lvdiffusor.reporting.refinement import refinement_section
from lvdiffusor.reporting.tables import divergence_rows, interval_text, markdown_table

PAPER_TRAINING = "9 hours on a single RTX 3090 (Adam, lr 2e-4, batch 16)"
# The paper's Table I: marginal KL on DinnerTable (Left-handed), per pair (its figure is not in the .tex).
PAPER_TABLE_ONE = {
    "rand_no_coll": {"Plate2Fork": 74.45, "Plate2Knife": 34.21, "Plate2Spoon": 12.40},
    "dallebot": {"Plate2Fork": 73.48, "Plate2Knife": 32.41, "Plate2Spoon": 11.52},
    "ours": {"Plate2Fork": 6.72, "Plate2Knife": 6.81, "Plate2Spoon": 12.59},
    "ours_no_llm": {"Plate2Fork": 72.29, "Plate2Knife": 35.17, "Plate2Spoon": 6.28},
    "ours_no_vlm": {"Plate2Fork": 78.46, "Plate2Knife": 27.42, "Plate2Spoon": 8.94},
}
BLOCK = re.compile(r"(<!-- report:(?P<name>[a-z_]+) -->\n)(?P<body>.*?)(<!-- /report:(?P=name) -->)", re.S)


class ReportError(LvdError, ValueError):
    """A results file the report reads is unreadable or lacks a field."""


@dataclass
class DomainResults:
    """What the report reads for one domain; None where a file is missing."""

    name: str
    title: str = ""  # the domain block's title, from metrics.json (its name when none is given)
    metrics: dict | None = None
    dataset: dict | None = None
    detect: dict | None = None
    execution: dict | None = None
    refine: dict | None = None  # refine.json: the per-rule table of what refinement repairs
    training: list[dict] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)


def _read_json(path: Path) -> dict | None:
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ReportError(f"{path}: not valid JSON: {err}") from None
    if not isinstance(data, dict):
        raise ReportError(f"{path}: expected a JSON object")
    return data


METHOD_KEYS = ("coverage", "goal_distance", "functional_accuracy", "collision_rate", "out_of_workspace_rate",
               "time_per_goal_s", "kl", "js", "vs")


def _check_metrics(path: Path, metrics: dict) -> None:
    for key in ("test_sets", "seeds", "num_samples"):
        if key not in metrics:
            raise ReportError(f"{path}: missing field {key!r}")
    for name, t in metrics["test_sets"].items():
        for key in ("methods", "num_scenes", "sensitivity"):
            if key not in t:
                raise ReportError(f"{path}: test_sets.{name}: missing field {key!r}")
        for method, m in t["methods"].items():
            for key in METHOD_KEYS:
                if key not in m:
                    raise ReportError(f"{path}: test_sets.{name}.methods.{method}: missing field {key!r}")
            if not {"mean", "ci95"} <= set(m["coverage"]):
                raise ReportError(f"{path}: test_sets.{name}.methods.{method}.coverage: needs 'mean' and 'ci95'")


def load_results(folders: Mapping[str, Path]) -> list[DomainResults]:
    """Returns every domain's results (missing files noted). `folders` maps a domain to its
    reports folder; a domain's title is its metrics.json's (compare writes it from the domain
    block), else its name."""
    out = []
    for name, folder in folders.items():
        files = DomainReports(Path(folder))
        r = DomainResults(name, name)
        r.metrics = _read_json(files.metrics)
        if r.metrics is not None:
            _check_metrics(files.metrics, r.metrics)
            r.title = str(r.metrics.get("title") or r.title)
        r.dataset = _read_json(files.dataset)
        r.detect = _read_json(files.detect)
        r.execution = _read_json(files.execution)
        r.refine = _read_json(files.refine)
        r.training = [t for p in sorted(files.train.glob("*.json")) if (t := _read_json(p)) is not None]
        r.missing = [f"{name}/{f.name}" for f, v in ((files.metrics, r.metrics), (files.dataset, r.dataset),
                                                       (files.detect, r.detect), (files.execution, r.execution))
                     if v is None]
        out.append(r)
    return out


def _fmt(v: Any, digits: int = 4) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _evaluated(results: Sequence[DomainResults]) -> list[DomainResults]:
    return [r for r in results if r.metrics is not None]


def _title(r: DomainResults) -> str:
    return r.title or r.name


# ------------------------------------------------------------------------------ tables


def fewer_seeds(metrics: Mapping, test_set: str, key: str) -> tuple[int, ...] | None:
    """Returns the seeds of method `key` where it was evaluated with fewer than the run (the
    ablations, `ablation_seed_count`); None where it has all of them or is absent."""
    m = metrics["test_sets"][test_set]["methods"].get(key)
    if m is None or len(m.get("seeds", metrics["seeds"])) >= len(metrics["seeds"]):
        return None
    return tuple(m["seeds"])


def row_label(evaluated: Sequence[DomainResults], test_set: str, key: str) -> str:
    """Returns a table row's method name, with its seeds where it has fewer than the run (the ablations)."""
    few = sorted({f for r in evaluated if (f := fewer_seeds(r.metrics, test_set, key)) is not None})
    if not few:
        return label(key)
    return f"{label(key)} (seed{'s' if max(len(f) for f in few) > 1 else ''} {' / '.join(', '.join(map(str, f)) for f in few)})"


def _table_methods(results: Sequence[DomainResults], test_set: str) -> tuple[list[DomainResults], list[str]]:
    """Returns the domains evaluated on `test_set` and every method any of them scored, in the
    report's order: the columns and rows of a methods x domains table."""
    evaluated = [r for r in _evaluated(results) if test_set in r.metrics["test_sets"]]
    return evaluated, method_order(sorted({k for r in evaluated for k in r.metrics["test_sets"][test_set]["methods"]}))


def score_table(results: Sequence[DomainResults], test_set: str, field_name: str = "coverage") -> str:
    """Returns methods x domains of one score: mean ± 95% interval over seeds, and ours' paired test."""
    evaluated, keys = _table_methods(results, test_set)
    rows = []
    for key in keys:
        row = [row_label(evaluated, test_set, key)]
        for r in evaluated:
            m = r.metrics["test_sets"][test_set]["methods"].get(key)
            if m is None:
                row.append("n/a")
                continue
            cell = interval_text(m[field_name])
            ours = r.metrics["test_sets"][test_set]["methods"].get("ours")
            if key != "ours" and ours is not None and key in ours["vs"]:
                cell += f" ({test_mark(ours['vs'][key][field_name])})"
            row.append(cell)
        rows.append(row)
    n = {r.name: r.metrics["test_sets"][test_set]["num_scenes"] for r in evaluated}
    return markdown_table(["Method"] + [f"{_title(r)} ({n[r.name]} scenes)" for r in evaluated], rows)


SIGNIFICANCE_KEY = ("bold where the difference is significant (uncorrected p < 0.05, one test per cell): "
                    "\"ours better\" where ours is closer in more scenes, \"ours worse\" where the method of the "
                    "row is; unmarked: no significant difference, a tie")


def test_mark(t: Mapping) -> str:
    """Returns a table cell's note on ours' paired test against its method: the scenes where ours is
    closer and the Wilcoxon p, in bold with "ours better" or "ours worse" where it is significant
    (lvdiffusor.reporting.claims.outcome), plain where it is a tie."""
    text = f"ours {t['wins']}/{t['wins'] + t['losses'] + t['ties']}, p {t['p']:.2g}"
    return {"win": f"**{text}, ours better**", "loss": f"**{text}, ours worse**", "tie": text}[outcome(t)]


def table_tests(results: Sequence[DomainResults], test_set: str, field_name: str = "coverage") -> int:
    """Returns the number of paired tests a score table shows (ours against each other method, per domain)."""
    return sum(1 for r in _evaluated(results) for t in [r.metrics["test_sets"].get(test_set)] if t
               for key, m in t["methods"].items() if key != "ours" and key in t["methods"].get("ours", {}).get("vs", {}))


def behind_section(results: Sequence[DomainResults], params: Mapping) -> list[str]:
    """Returns the report's lines on the cells where ours' mean coverage is not below
    DALL-E-Bot-style's, each with stage compare's figure of the scenes where ours falls furthest
    behind it (reports/domains/D/figures/<test set>_behind_dallebot.png, the first seed's goals)."""
    if not int(params.get("eval", {}).get("gallery_scenes", 0)):
        return []
    cells, fine = [], []
    for name, what in TEST_SETS.items():
        for r in _evaluated(results):
            methods = r.metrics["test_sets"].get(name, {}).get("methods", {})
            if "ours" not in methods or BEHIND_RIVAL not in methods:
                continue
            ours, rival = methods["ours"]["coverage"]["mean"], methods[BEHIND_RIVAL]["coverage"]["mean"]
            figure = f"domains/{r.name}/figures/{name}_behind_{BEHIND_RIVAL}.png"
            if ours < rival:
                fine.append(f"[{_title(r)}, {what}]({figure})")
                continue
            t = methods["ours"]["vs"][BEHIND_RIVAL]["coverage"]
            n = t["wins"] + t["losses"] + t["ties"]
            seed = (r.metrics.get("seeds") or ["?"])[0]
            cells += [f"**{_title(r)}, {what}**: ours {_fmt(ours)} m² against {label(BEHIND_RIVAL)}'s {_fmt(rival)} "
                      f"(means over the seeds; ours closer in {t['wins']} of {n} scenes, Wilcoxon p {t['p']:.2g}). The "
                      f"scenes where ours falls furthest behind on seed {seed}'s goals, with each method's closest goal "
                      "and its score on that seed:", "",
                      f"![ours behind {label(BEHIND_RIVAL)}: {r.name}, {name}]({figure})", ""]
    if not cells and not fine:
        return []
    out = [f"### Where ours is not closer than {label(BEHIND_RIVAL)}", ""]
    out += cells or [f"Ours' mean coverage is below {label(BEHIND_RIVAL)}'s in every domain and test set scored "
                     "above.", ""]
    if fine:
        out += ["For the other cells, the same figure (the scenes where ours is furthest behind, or least ahead): "
                + ", ".join(fine) + ".", ""]
    return out


def layout_table(results: Sequence[DomainResults], test_set: str) -> str:
    """Returns methods x domains of functional accuracy / collision rate / out-of-workspace rate
    (means over seeds), two rows per method: "raw", its goals as it emits them, and "treated", the
    same goals after the common collision treatment (the executor's goal repair, metrics.json's
    "treated" block; n/a where a metrics.json has none), with the share of goals the repair changed."""
    rates = ("functional_accuracy", "collision_rate", "out_of_workspace_rate")
    evaluated, keys = _table_methods(results, test_set)
    rows = []
    for key in keys:
        for kind in ("raw", "treated"):
            row = [f"{row_label(evaluated, test_set, key)} ({kind})"]
            for r in evaluated:
                m = r.metrics["test_sets"][test_set]["methods"].get(key)
                m = m if m is None or kind == "raw" else m.get("treated")
                if m is None:
                    row.append("n/a")
                    continue
                cell = " / ".join(f"{m[k]['mean']:.2f}" for k in rates)
                if kind == "treated":
                    cell += f" ({m['goals_repaired'] / m['goals']:.0%} repaired)"
                row.append(cell)
            rows.append(row)
    row = ["(test layouts)"]
    for r in evaluated:
        ref = r.metrics["test_sets"][test_set]["reference"]
        row.append(" / ".join(f"{ref[k]:.2f}" for k in rates))
    rows.append(row)
    return markdown_table(["Method"] + [_title(r) for r in evaluated], rows)


def orientation_table(results: Sequence[DomainResults], test_set: str) -> str:
    """Returns methods x domains of the goals as poses (metrics.json's `orientation` block, raw goals):
    SE(2) coverage (mean over seeds, m²) / the closest goal's median yaw error / its share within
    10°, over the objects whose symmetry is not full; n/a where a metrics.json has no such block."""
    evaluated, keys = _table_methods(results, test_set)
    rows = []
    for key in keys:
        row = [row_label(evaluated, test_set, key)]
        for r in evaluated:
            o = r.metrics["test_sets"][test_set]["methods"].get(key, {}).get("orientation")
            yaw = None if o is None else o["yaw"].get("all")
            if o is None or yaw is None:
                row.append("n/a")
                continue
            row.append(f"{o['se2_coverage']['mean']:.4f} / {yaw['median_deg']:.1f}° / {yaw['within_10deg']:.0%}")
        rows.append(row)
    return markdown_table(["Method"] + [_title(r) for r in evaluated], rows)


def relative_yaw_table(results: Sequence[DomainResults], test_set: str) -> str | None:
    """Returns methods x (domain, pair) of the relative yaw's KL(test || generated) (mean over seeds)
    for the kl_pairs of which neither object is round; None where no domain has such a pair."""
    evaluated, keys = _table_methods(results, test_set)
    columns = []
    for r in evaluated:
        ours = r.metrics["test_sets"][test_set]["methods"].get("ours", {}).get("orientation")
        columns += [(r, pair) for pair in (ours or {}).get("kl", {})]
    if not columns:
        return None
    rows = []
    for key in keys:
        row = [row_label(evaluated, test_set, key)]
        for r, pair in columns:
            o = r.metrics["test_sets"][test_set]["methods"].get(key, {}).get("orientation")
            kl = None if o is None else o["kl"].get(pair)
            # KL is never negative: two equal densities give a rounding's -1e-17, shown as 0.00, not -0.00.
            row.append(interval_text(None if kl is None else {**kl, "mean": max(kl["mean"], 0.0)}, 2))
        rows.append(row)
    return markdown_table(["Method"] + [f"{_title(r)}: {pair}" for r, pair in columns], rows)


def orientation_section(results: Sequence[DomainResults]) -> list[str]:
    """Returns the report's section on the goals as poses: the orientation table and the relative
    yaw's KL on each test set."""
    out = ["## Orientation (goals as poses)", "",
           "Every method's raw goals scored as poses (`orientation` in metrics.json): the SE(2) coverage, the position "
           "term plus λ times the squared turn modulo the object's symmetry, λ = (2 cm / 10°)², so that an object at "
           "execution's position tolerance costs what one at its yaw tolerance costs (m², mean over seeds); then, for "
           "the goal closest to each test layout in SE(2), the median yaw error and the share within 10° of its "
           "objects whose symmetry is not full (the seeds pooled; per category in metrics.json's "
           "`orientation.yaw`). The position-only coverage above stays the paper's score. A method whose goals keep "
           "the yaws upright scores its test layouts' turns as errors here.", ""]
    for name, what in TEST_SETS.items():
        out += [f"On {what} (SE(2) coverage / median yaw error / within 10°):", "", orientation_table(results, name), ""]
        table = relative_yaw_table(results, name)
        if table is not None:
            out += [f"The relative yaw of the pairs of which neither object is round, KL(test ‖ generated) on the "
                    f"pair's circle (mean ± 95% interval over seeds; n/a where a method's goals hold too few), on {what}:",
                    "", table, ""]
    return out


def claims_table(claims: Sequence[Claim]) -> str:
    """Returns one row per claim: its source and its verdict on each test set."""
    names = list(dict.fromkeys(c.test_set for c in claims))
    by = {(c.key, c.test_set): c for c in claims}
    rows = []
    for key in dict.fromkeys(c.key for c in claims):
        first = by[(key, names[0])]
        rows.append([first.text, "paper" if first.source == "paper" else "our target"]
                    + [_verdict(by[(key, n)]) if (key, n) in by else "n/a" for n in names])
    return markdown_table(["Claim", "source"] + [TEST_SETS.get(n, n) for n in names], rows)


def _verdict(c: Claim) -> str:
    return {True: "holds", False: "**does not hold**", None: "cannot be checked"}[c.holds]


def execution_table(results: Sequence[DomainResults]) -> str:
    """Returns one row per domain of the pybullet execution's figures."""
    rows = []
    for r in results:
        e = r.execution
        if e is None:
            rows.append([r.name] + ["missing"] * 9)
            continue
        try:  # the keys of sim/metrics.py: a renamed one is an error here, never a silent 0
            rows.append([r.name, str(e["objects"]), f"{100 * e['success_rate']:.1f}%",
                         f"{e['median_yaw_error_deg']:.2f}° / {e['max_yaw_error_deg']:.1f}°",
                         f"{100 * e['scene_success_rate']:.0f}%", str(e["knocked_over"]),
                         str(e["left_table"]), str(e["collisions"]), f"{e['goals_repaired']} of {e['goals']}",
                         _failures(e["failures"])])
        except KeyError as key:
            raise ReportError(f"reports/domains/{r.name}/execution.json: no field {key}") from None
    return markdown_table(["domain", "objects", f"within {_tolerance(_measured_tolerance(results))}",
                           "yaw error, median / max", "scenes fully done", "knocked over", "off the table", "collisions",
                           "goals repaired", "failures"], rows)


def _measured_tolerance(results: Sequence[DomainResults]) -> dict:
    """Returns the success tolerances the executions were measured with, as a sim block for
    _tolerance (execution.json's success_tolerance_m and success_yaw_tolerance_deg; a question mark
    where no execution.json has them, or where two domains were measured with different ones)."""
    found = {(e.get("success_tolerance_m"), e.get("success_yaw_tolerance_deg")) for r in results
             if (e := r.execution) is not None}
    cm, deg = found.pop() if len(found) == 1 else (None, None)
    return {"success_tolerance": cm, "success_yaw_tolerance_deg": deg}


def _failures(counts: Mapping[str, int]) -> str:
    """Returns execution.json's `failures` as `reason n, ...` (none: an em dash)."""
    return ", ".join(f"{reason} {n}" for reason, n in sorted(counts.items())) or "—"


def execution_intro(results: Sequence[DomainResults], params: Mapping) -> str:
    """Returns the paragraph above the execution table: the arm, the scenes, what each column counts."""
    sim = params.get("sim", {})
    split = next((r.execution.get("execution_split") for r in results if r.execution), None)
    scenes = (f"{len(split['scenes'])} of the {split['test_scenes']} test scenes of `full` per domain, drawn with "
              f"`sim.scene_seed` {split['seed']} (the execution split; not the first scenes, which the planner was "
              "debugged on)") if split else "the test scenes of `full` (execution.json names no execution split)"
    return (f"The arm is a UR10 (the paper's) with its link lengths scaled {sim.get('arm', {}).get('scale', '?')}x so that "
            "one fixed mount reaches the whole office desk, with a suction tip. It executes the goals of seed "
            f"{params.get('seeds', ['?'])[0]}'s `full` model for {scenes}, from a seeded cluttered start (every object at "
            "a random yaw). The tool turns each held object about z to its goal yaw in transit, the least turn modulo "
            f"its symmetry, within the arm's joint limits. An object succeeds within {_tolerance(sim)} of its goal "
            "pose modulo its symmetry, upright, on the table; "
            "the yaw error is of the objects whose symmetry is not full. *Collisions* "
            "counts the contacts a handled object starts with another object (execution.json `collisions`).")


def _tolerance(sim: Mapping) -> str:
    """Returns execution's success tolerance as params.yaml's sim block states it ("2 cm and 10°"),
    with a question mark for a value the report was not given."""
    cm = sim.get("success_tolerance")
    deg = sim.get("success_yaw_tolerance_deg")
    return f"{'?' if cm is None else f'{100 * cm:g}'} cm and {'?' if deg is None else f'{deg:g}'}°"


def paper_table_one(r: DomainResults, test_set: str = PIPELINE) -> str:
    """Returns the paper's Table I beside ours (on `test_set`): KL per pair, and each method's ratio to ours."""
    t = r.metrics["test_sets"].get(test_set)
    if t is None:
        return f"{TEST_SETS.get(test_set, test_set)} was not evaluated."
    pairs = list(PAPER_TABLE_ONE["ours"])
    rows = []
    for key in method_order(list(PAPER_TABLE_ONE)):
        m = t["methods"].get(key, {})
        cells = [label(key)]
        for p in pairs:
            ours_kl = (t["methods"].get("ours", {}).get("kl", {}).get(p) or {}).get("mean")
            mine = (m.get("kl", {}).get(p) or {}).get("mean")
            paper = PAPER_TABLE_ONE[key][p]
            ratio = "n/a" if mine is None or not ours_kl else f"{mine / ours_kl:.1f}x"
            cells.append(f"{paper:.2f} ({paper / PAPER_TABLE_ONE['ours'][p]:.1f}x) | "
                         f"{_fmt(mine, 2)} ({ratio})")
        rows.append(cells)
    header = ["Method"] + [f"{p}: paper (ratio) \\| ours (ratio)" for p in pairs]
    return markdown_table(header, rows)


def orderings(r: DomainResults, test_set: str = PIPELINE) -> list[str]:
    """Returns per pair the paper's order of its methods by KL beside ours (on `test_set`; the paper's
    methods only)."""
    t = r.metrics["test_sets"].get(test_set, {})
    lines = []
    for p in PAPER_TABLE_ONE["ours"]:
        paper = sorted(PAPER_TABLE_ONE, key=lambda k: PAPER_TABLE_ONE[k][p])
        mine = sorted((k for k in PAPER_TABLE_ONE if (t.get("methods", {}).get(k, {}).get("kl", {}).get(p))),
                      key=lambda k: t["methods"][k]["kl"][p]["mean"])
        lines.append(f"- {p}: paper {' < '.join(label(k) for k in paper)}; ours {' < '.join(label(k) for k in mine) or 'n/a'}"
                     f" ({'same order' if paper == mine else 'a different order'}).")
    return lines


def table_one_section(r: DomainResults) -> list[str]:
    """Returns the section of the paper's Table I beside ours, on each test set: the paper's methods
    (its rows, and the orderings the claim reads) apart from the rows it never had."""
    out = ["## Marginal divergences on DinnerTable (Left-handed): the paper's Table I beside ours", "",
           "The paper's Table I (KL, its scale) and ours, with every method's ratio to Ours; the scales differ (the "
           "density estimate, its grid and floor are ours), so compare orderings and ratios, not values. The "
           "orderings and the Table I claim use the paper's methods only (" + ", ".join(map(label, PAPER_METHODS))
           + "); the methods the paper never had are in a table of their own below each. An ordering is of "
           "estimates (divergences of the layouts of all scenes pooled), which no per-scene test reaches: it is "
           "checked under every kernel floor, not tested.", ""]
    for name, what in TEST_SETS.items():
        t = r.metrics["test_sets"].get(name)
        if t is None:
            out += [f"### On {what}", "", f"{what} was not evaluated.", ""]
            continue
        pairs = list(t["methods"]["ours"]["kl"])
        paper = {k: m for k, m in t["methods"].items() if k in PAPER_METHODS}
        extra = {k: m for k, m in t["methods"].items() if k not in PAPER_METHODS}
        out += [f"### On {what}", "", paper_table_one(r, name), *orderings(r, name), "",
                "The paper's methods, KL(test ‖ generated) and Jensen-Shannon, mean ± 95% interval over seeds:", "",
                markdown_table(["Method"] + pairs, divergence_rows(paper, pairs, "kl")),
                markdown_table(["Method (JS)"] + pairs, divergence_rows(paper, pairs, "js"))]
        if extra:
            out += ["Rows the paper never had (our baselines and variants; not part of the comparison with the "
                    "paper, nor of the claim), the same measures:", "",
                    markdown_table(["Method"] + pairs, divergence_rows(extra, pairs, "kl")),
                    markdown_table(["Method (JS)"] + pairs, divergence_rows(extra, pairs, "js"))]
        out += [f"JS under each kernel std floor ({', '.join(t['sensitivity']['js'])}) is what the claim checks.", ""]
    out += ["KL depends on its probability floor where a method's density misses the test's; JS is bounded and needs "
            f"none. The KL sensitivity is in `reports/domains/{TABLE_ONE_DOMAIN}/metrics.json` (`sensitivity`).", ""]
    return out


# ------------------------------------------------------------------------------ the studies' tests

VERDICT_WORDS = {"win": "ours beats DALL-E-Bot-style", "loss": "ours loses to DALL-E-Bot-style",
                 "tie": "no significant difference (a tie)"}


def study_test(scenes: Mapping | None) -> dict | None:
    """Returns the paired Wilcoxon test of ours against DALL-E-Bot-style on a study point's per-scene
    coverage (studies.per_scene(), one seed); None where the study's file holds only means."""
    cov = (scenes or {}).get("coverage", {})
    if "ours" not in cov or "dallebot" not in cov:
        return None
    return paired_test(cov["ours"], cov["dallebot"])


def _tested(t: Mapping, words: Mapping[str, str] = VERDICT_WORDS, closer: str = "ours") -> str:
    """Returns a paired test in words: its verdict (`words` of outcome()), who is closer in how many scenes, p."""
    n = t["wins"] + t["losses"] + t["ties"]
    return f"{words[outcome(t)]} ({closer} closer in {t['wins']}/{n}, p {t['p']:.2g})"


def _scaling_point(r: Mapping, test_set: str) -> Mapping | None:
    """Returns a scaling study point's scores on `test_set`: the point itself on the pipeline split, its
    BENCHMARK block on the benchmark (None where it has none)."""
    return r if test_set == PIPELINE else r.get(BENCHMARK)


def scaling_tests(s: Mapping) -> dict[tuple[str, str], list[tuple[float, Mapping, dict | None]]]:
    """Returns (domain, test set) -> [(multiplier, the point's scores, its test or None)] of the scaling study."""
    out = {}
    for d, per in s.get("domains", {}).items():
        for test_set in (PIPELINE, BENCHMARK):
            points = [(r["multiplier"], _scaling_point(r, test_set)) for r in per]
            out[(d, test_set)] = [(m, b, study_test(b.get("per_scene"))) for m, b in points
                                  if b and b.get("dallebot_coverage") is not None]
    return out


SIZE_WORDS = {"win": "more data helps", "loss": "more data hurts", "tie": "no significant difference (a tie)"}


def size_tests(s: Mapping) -> dict[tuple[str, str], list[tuple[float, float, dict]]]:
    """Returns (domain, test set) -> [(smaller multiplier, larger one, the paired Wilcoxon test of ours at the
    larger size against ours at the smaller)] for each pair of successive sizes of the scaling study whose
    points hold per-scene coverage on the same scenes: whether more data helps ours, tested."""
    out = {}
    for d, per in s.get("domains", {}).items():
        for test_set in (PIPELINE, BENCHMARK):
            points = sorted(((r["multiplier"], (_scaling_point(r, test_set) or {}).get("per_scene")) for r in per),
                            key=lambda mp: mp[0])
            pairs = []
            for (m0, a), (m1, b) in zip(points, points[1:]):
                ours_a, ours_b = ((x or {}).get("coverage", {}).get("ours") for x in (a, b))
                if ours_a is None or ours_b is None or a.get("scene_ids") != b.get("scene_ids"):
                    continue
                pairs.append((m0, m1, paired_test(ours_b, ours_a)))
            out[(d, test_set)] = pairs
    return out


def gap_change(first: Mapping, last: Mapping) -> tuple[str, dict] | None:
    """Returns how the per-scene gap DALL-E-Bot-style minus ours changes from one sweep point's scores
    (`per_scene()` of a domain and test set) to another's: the paired Wilcoxon test where both hold the
    same scenes (the benchmark), else the Mann-Whitney U test (the pipeline split, redrawn with the rates);
    None without per-scene scores. The result is ("grows" | "shrinks" | "no significant change", test)."""
    gaps = []
    for point in (first, last):
        cov = (point or {}).get("coverage", {})
        if "ours" not in cov or "dallebot" not in cov:
            return None
        gaps.append([d - o for d, o in zip(cov["dallebot"], cov["ours"])])
    if first.get("scene_ids") and first.get("scene_ids") == last.get("scene_ids"):
        t = paired_test(gaps[0], gaps[1])  # a "win": the first gap is smaller, so it grows
        return {"win": "grows", "loss": "shrinks", "tie": "no significant change"}[outcome(t)], {**t, "test": "Wilcoxon"}
    t = larger(gaps[1], gaps[0])
    word = "no significant change" if t["p"] >= ALPHA else "grows" if t["share"] > 0.5 else "shrinks"
    return word, {**t, "test": "Mann-Whitney U"}


def sweep_tests(sweep: Mapping) -> list[dict]:
    """Returns per rate, test set and domain of the error-rate sweep: the test of ours against
    DALL-E-Bot-style at each value (None without per-scene scores) and the change of the gap from the
    first value to the last (gap_change)."""
    out = []
    for rate, rows in sweep.get("rates", {}).items():
        for test_set in (BENCHMARK, PIPELINE):
            for d in sweep.get("domains", []):
                blocks = [(r["value"], (r.get("per_scene") or {}).get(test_set, {}).get(d)) for r in rows
                          if d in r["coverage"].get(test_set, {})]
                if not blocks:
                    continue
                points = [(v, study_test(b)) for v, b in blocks]
                change = gap_change(blocks[0][1], blocks[-1][1]) if len(blocks) > 1 else None
                out.append({"rate": rate, "test_set": test_set, "domain": d, "points": points, "change": change,
                            "values": (blocks[0][0], blocks[-1][0])})
    return out


def study_test_count(studies: Mapping[str, dict]) -> int:
    """Returns the number of hypothesis tests the study lines run."""
    n = 0
    if studies.get(SCALING):
        n += sum(t is not None for pts in scaling_tests(studies[SCALING]).values() for _, _, t in pts)
        n += sum(len(pairs) for pairs in size_tests(studies[SCALING]).values())
    if studies.get(ERROR_RATES):
        n += sum(sum(t is not None for _, t in e["points"]) + (e["change"] is not None)
                 for e in sweep_tests(studies[ERROR_RATES]))
    return n


def tests_paragraph(results: Sequence[DomainResults], studies: Mapping[str, dict], claims: Sequence[Claim]) -> str:
    """Returns the report's count of its hypothesis tests and how each family is corrected."""
    family = claims[0].family if claims else 0
    cells = sum(table_tests(results, name) for name in TEST_SETS)
    in_studies = study_test_count(studies)
    in_joint = joint_test_count(_evaluated(results))
    total = family + 2 * cells + in_studies + in_joint
    return (f"This report runs {total} hypothesis tests. The {family} behind the table above "
            "(every claim, domain and test set: paired Wilcoxon tests of per-scene coverage, and for the left-handed "
            "gap the Mann-Whitney U test of the per-scene gaps of a left-handed domain against its vanilla one, which "
            "are other scenes) are one family: each p is Holm-adjusted over all "
            f"{family} (Holm's step-down: the i-th smallest p times {family} - i + 1, made monotone) before it is "
            f"compared with {ALPHA}, so the chance of any false verdict in the table stays below {ALPHA}. The "
            f"coverage and single-goal distance tables below show {cells} paired tests each (ours against each "
            "method, per domain and test set) with their uncorrected p, and the study lines "
            f"{in_studies} (one seed per point, uncorrected), and the section on one model for many functions "
            f"{in_joint} (uncorrected): read a lone marked cell among many with that in mind. "
            "The thresholds of our own targets (97% functional, 5% collisions) are bars on measured rates, not tests.")


# ------------------------------------------------------------------------------ README blocks


def readme_blocks(results: Sequence[DomainResults], claims: Sequence[Claim]) -> dict[str, str]:
    """Returns the README's result blocks: name -> Markdown (the single source of their numbers)."""
    blocks = {}
    for name, what in TEST_SETS.items():
        blocks[f"coverage_{name}"] = (
            f"Coverage score on {what} (m², mean ± 95% interval over the seeds, of the raw goals: each method's "
            "goals as it emits them, before any repair; in brackets: the scenes where ours "
            f"is closer, and the Wilcoxon p-value, {SIGNIFICANCE_KEY}):\n\n"
            + score_table(results, name))
        blocks[f"layouts_{name}"] = (
            f"Functional accuracy / collision rate / out-of-workspace rate on {what} (mean over the seeds) of each "
            "method's goals raw (as it emits them) and treated (after the goal repair execution applies, offered to "
            "every method; in brackets the share it changed; a repaired goal keeps the rules too); a collision is "
            "two boxes overlapping by more than 0.1 cm² that are not a stacking pair:\n\n"
            + layout_table(results, name))
    blocks["claims"] = claims_table(claims)
    blocks["detection"] = detection_table(results)
    blocks["datasets"] = _dataset_stats(results)
    blocks["execution"] = execution_table(results)
    blocks["training"] = _training_summary(results)
    return blocks


def detection_table(results: Sequence[DomainResults]) -> str:
    """Returns one row per domain of the detector's scores against what the procedural VLM drew."""
    rows = []
    for r in results:
        d = r.detect
        if d is None:
            rows.append([r.name] + ["missing"] * 6)
            continue
        rows.append([r.name, str(d.get("images")), _fmt(d.get("precision"), 3), _fmt(d.get("recall"), 3),
                     _fmt(d.get("category_accuracy"), 3), _fmt(d.get("recall_isolated"), 3),
                     _fmt(d.get("category_accuracy_isolated"), 3)])
    return markdown_table(["domain", "images", "precision", "recall", "category accuracy", "recall, non-overlapping",
                           "accuracy, non-overlapping"], rows)


def _dataset_stats(results: Sequence[DomainResults]) -> str:
    from lvdiffusor.dataset_variants import statistics_table

    return statistics_table({r.name: r.dataset for r in results if r.dataset is not None}) + "\n"


def _training_summary(results: Sequence[DomainResults]) -> str:
    rows = []
    for r in results:
        if not r.training:
            continue
        seconds = [float(t["seconds"]) for t in r.training if t.get("seconds") is not None]
        rows.append([r.name, str(len(r.training)), str(r.training[0].get("train_scenes")), str(r.training[0].get("steps")),
                     f"{sum(seconds):.0f}", f"{min(seconds):.0f}-{max(seconds):.0f}" if seconds else "n/a"])
    return markdown_table(["domain", "models", "train scenes (full)", "steps", "seconds, all models", "seconds per model"], rows)


def sync_readme(path: Path, blocks: Mapping[str, str]) -> str:
    """Returns the text of `path` with every marked block replaced by `blocks`' (write it to keep it).

    A block marker in the file whose name `blocks` lacks raises ReportError naming it.
    """
    text = path.read_text(encoding="utf-8")

    def fill(match: re.Match) -> str:
        name = match.group("name")
        if name not in blocks:
            raise ReportError(f"{path}: block {name!r} is not one the report writes ({sorted(blocks)})")
        return f"{match.group(1)}{blocks[name].rstrip()}\n{match.group(4)}"

    return BLOCK.sub(fill, text)


def short_name(domain: str, taken: set[str]) -> str:
    """Returns a domain's short key in the headline: the initials of its name's parts (dinner_vanilla:
    dv), or the whole name where two domains would share them."""
    short = "".join(part[0] for part in domain.split("_") if part)
    return domain if short in taken else short


def headline(results: Sequence[DomainResults]) -> dict:
    """Returns the headline metrics (reports/headline.json, the DVC metrics): per domain ours'
    coverage on the pipeline's test split (cs), functional accuracy (func) and collision rate
    (coll), each domain under its short name (short_name); and the detector's recall and the
    execution's success rate averaged over the domains. Small enough for `dvc exp show` in 200
    columns; every other figure is in reports/domains/D/metrics.json."""
    out: dict = {"cs": {}, "func": {}, "coll": {}}
    taken: set[str] = set()
    for r in results:
        key = short_name(r.name, taken)
        taken.add(key)
        ours = ((r.metrics or {}).get("test_sets", {}).get(PIPELINE, {}).get("methods", {}).get("ours"))
        if ours is not None:
            out["cs"][key] = round(ours["coverage"]["mean"], 5)
            out["func"][key] = round(ours["functional_accuracy"]["mean"], 3)
            out["coll"][key] = round(ours["collision_rate"]["mean"], 3)
    recall = [float(r.detect["recall"]) for r in results if r.detect is not None]
    success = [float(r.execution["success_rate"]) for r in results if r.execution is not None]
    out["recall"] = round(sum(recall) / len(recall), 4) if recall else None
    out["exec"] = round(sum(success) / len(success), 4) if success else None
    return out


# ------------------------------------------------------------------------------ the report


def _seeds_line(metrics: Mapping) -> str:
    """Returns the set-up's line on seeds: ours' and the ablations' (metrics.json's methods.K.seeds)."""
    first = next(iter(metrics["test_sets"]))
    ablations = sorted({f for k in ("ours_no_llm", "ours_no_vlm") if (f := fewer_seeds(metrics, first, k)) is not None})
    line = f"- Seeds {metrics['seeds']}: one model of each dataset variant per seed, and every method evaluated with each seed"
    if ablations:
        line += (f", except the ablations (w/o LLM, w/o VLM): trained and evaluated with seeds "
                 f"{' and '.join(str(list(a)) for a in ablations)} only (`ablation_seed_count`)")
    return line + (". A score is the mean over the method's seeds ± the half-width of its 95% Student-t interval "
                   "(none with one seed).")


def _sampler_value(sampler: Mapping, key: str) -> Any:
    """Returns params.yaml's sampler.KEY that the set-up describes; ReportError names a missing one."""
    if key not in sampler:
        raise ReportError(f"params.yaml sampler.{key}: missing; the report describes the sampler the goals were drawn with")
    return sampler[key]


def _setup(results: Sequence[DomainResults], params: Mapping) -> list[str]:
    ev = dict(params.get("eval") or {})
    sampler = dict(params.get("sampler") or {})
    temperature, prior = (_sampler_value(sampler, key) for key in ("temperature", "prior"))
    guidance = dict(sampler.get("guidance") or {})
    repulsion = dict(sampler.get("repulsion") or {})
    first = _evaluated(results)[0].metrics
    sizes = {name: t["num_scenes"] for name, t in first["test_sets"].items()}
    return [
        "## Set-up", "",
        "- Methods: **Ours** (the model trained on the `full` dataset, sampled with collision guidance at "
        f"temperature {temperature}, {prior} prior draws), **Ours "
        "(unguided)** (the same model without guidance), **Ours (temperature 1, iid)** (the same model at its own "
        "distribution, the K goals of a scene drawn independently, where the sampler differs from that), "
        "**Ours w/o LLM** (`no_llm`) and **Ours w/o VLM** (`no_vlm`), sampled as ours; **Lookup** (for each test "
        "configuration the nearest training layouts of `full` with the same objects, copied onto them); "
        "**DALL-E-Bot-style** (the same VLM backend and detector, at most "
        f"{ev.get('dallebot', {}).get('max_attempts', 'n/a')} images per goal, a goal whose images all fail the "
        "filter scored as a Rand-No-Coll layout); **Rand-No-Coll** (random, collision-free, inside the workspace).",
        _seeds_line(first),
        f"- Two test sets per domain: {TEST_SETS[PIPELINE]} ({sizes.get(PIPELINE, 'n/a')} configurations in the "
        "first domain; from the same generator as the training data, so ours is scored in-distribution) and "
        f"{TEST_SETS[BENCHMARK]} ({sizes.get(BENCHMARK, 'n/a')} layouts written by hand from table-setting and "
        "desk-ergonomics guides, `benchmarks/README.md`; no generator made them).",
        f"- K = {first['num_samples']} goals per configuration. Coverage score: min over the K goals of the summed "
        "squared distance (m²) to the ground truth, same-category objects matched by the Hungarian algorithm; "
        "single-goal distance: the mean over the K goals instead of the min.",
        "- Significance: per test scene, each method's score averaged over the seeds; the Wilcoxon signed-rank test "
        "(scipy, two-sided) of ours against each method over the scenes. A claim that one method beats another holds "
        "only where p < 0.05 (in the claims table, p Holm-adjusted over the table's tests) and it is closer in more "
        "scenes than not; one significantly closer in fewer scenes loses, and the tables mark that as plainly.",
        f"- Sampler `{sampler.get('name')}` "
        f"({', '.join(f'{k}={v}' for k, v in sampler.items() if k not in ('name', 'guidance', 'repulsion'))}); "
        f"guidance {', '.join(f'{k}={v}' for k, v in guidance.items()) or 'none'}; "
        + (f"repulsion between the K goals of a scene {', '.join(f'{k}={v}' for k, v in repulsion.items())}"
           if repulsion.get("weight") else "no repulsion between the K goals of a scene")
        + " (`docs/diffusion.md`).",
        "",
    ]


def _drivers(params: Mapping, studies: Mapping[str, dict], stale: Mapping[str, str | None]) -> list[str]:
    errors = dict((params.get("vlm") or {}).get("errors") or {})
    out = ["## What drives the contrasts", "",
           "Every number here comes from the embedded stand-ins (procedural VLM, pixel detector, rules reasoner), not "
           "from SDXL and GPT-4. The contrasts between methods follow from the stand-ins' error rates, which are inputs "
           f"(`conf/vlm/procedural.yaml`: {', '.join(f'{k} {v}' for k, v in errors.items())}). In particular the "
           f"procedural VLM ignores a left-handed request with probability {errors.get('ignore_handedness', 'n/a')}: "
           "the left-handed gap between DALL-E-Bot-style (which samples that VLM) and ours (whose training data the "
           "reasoner corrects) is set by that rate, and is not a finding about real text-to-image models.", ""]
    sweep = studies.get(ERROR_RATES)
    if sweep:
        out += ([stale[ERROR_RATES], ""] if stale.get(ERROR_RATES) else [])
        out += ["![error-rate sweep](error_rates.png)", "", sweep_summary(sweep), ""]
    else:
        out += ["The sweep of those rates has not been run here (`lvd study error-rates`, reports/studies/README.md).", ""]
    return out


def sweep_summary(sweep: Mapping) -> str:
    """Returns one paragraph on how the left-handed gap responds to each swept rate, on each test set,
    with ours' own coverage at every point (its spread is the noise of one seed per point)."""
    parts, ours = [], []
    for rate, rows in sweep.get("rates", {}).items():
        for test_set in (BENCHMARK, PIPELINE):
            pts = ", ".join(f"{r['value']:g}: {r['gaps'][test_set]['left_gap']:+.4f}" for r in rows
                            if r["gaps"].get(test_set, {}).get("left_gap") is not None)
            if pts:
                parts.append(f"`vlm.errors.{rate}` on the {test_set} layouts ({pts})")
        for r in rows:
            per = [c for c in r["coverage"].get(BENCHMARK, {}).values() if "ours" in c and "dallebot" in c]
            if per:
                ours.append((rate, r["value"], sum(c["ours"] for c in per) / len(per),
                             sum(c["dallebot"] for c in per) / len(per)))
    text = ("Measured by `lvd study error-rates` (one DVC experiment per value, seed "
            f"{sweep.get('seed', 0)}, domains {', '.join(sweep.get('domains', []))}, at commit "
            f"{sweep.get('commit', 'n/a')[:10]}), DALL-E-Bot-style minus ours in coverage (m², mean of the "
            "left-handed domains; positive: ours is better): " + "; ".join(parts) + ".")
    if ours:
        text += (" The coverage itself on the benchmark layouts at each point, ours / DALL-E-Bot-style: "
                 + ", ".join(f"{rate} {v:g}: {c:.4f} / {d:.4f}" for rate, v, c, d in ours) + ".")
    tests = sweep_tests(sweep)
    if not tests or any(t is None for e in tests for _, t in e["points"]):
        return text + (" These are descriptive only: this study's file holds means, not per-scene scores, so no "
                       "difference above is tested and none is a verdict (rerun `lvd study error-rates` to record them).")
    lines = []
    for e in tests:
        line = (f"`{e['rate']}` on the {e['test_set']} layouts of {e['domain']}: "
                + ", ".join(f"{v:g}: {_tested(t)}" for v, t in e["points"]))
        if e["change"] is not None:
            word, t = e["change"]
            line += (f"; from {e['values'][0]:g} to {e['values'][1]:g} the per-scene gap {word} ({t['test']}, "
                     f"p {t['p']:.2g})")
        lines.append(line)
    return text + (" Tested (per point, the paired Wilcoxon test of ours against DALL-E-Bot-style over the scenes, "
                   "one seed, uncorrected; the change of the gap between the first and the last value: paired "
                   "Wilcoxon where both points score the same scenes, else Mann-Whitney U): " + "; ".join(lines) + ".")


def _scaling(studies: Mapping[str, dict], stale: Mapping[str, str | None]) -> list[str]:
    s = studies.get(SCALING)
    out = ["## Data scaling", ""]
    if not s:
        return out + ["The data-scaling study has not been run here (`lvd study scaling`, reports/studies/README.md).", ""]
    out += [stale[SCALING], ""] if stale.get(SCALING) else []
    rows = [[d, f"{r['multiplier']:g}x", str(r["train_scenes"]), _fmt(r.get("coverage"), 4),
             _fmt(r.get("dallebot_coverage"), 4), _fmt(r.get(BENCHMARK, {}).get("coverage"), 4),
             _fmt(r.get(BENCHMARK, {}).get("dallebot_coverage"), 4), _fmt(r.get("goal_distance"), 4),
             _fmt(r.get("functional_accuracy"), 3), _fmt(r.get("collision_rate"), 3), _fmt(r.get("train_seconds"), 0)]
            for d, per in s["domains"].items() for r in per]
    commits = s.get("commits") or {d: s.get("commit") for d in s["domains"]}
    if len(set(commits.values())) == 1:
        run = f"at commit {(next(iter(commits.values())) or 'n/a')[:10]}; domains run: {', '.join(s['domains'])}"
    else:
        run = "domains run at commit " + ", ".join(f"{d} {(commits.get(d) or 'n/a')[:10]}" for d in s["domains"])
    return out + ["![data scaling](scaling.png)", "",
                  f"Ours with {', '.join(f'{m:g}x' for m in s.get('multipliers', []))} the paper's training sizes "
                  f"(`lvd study scaling`, seed {s.get('seed', 0)}, {run}), on the pipeline's test split and on the "
                  "benchmark's layouts, each beside "
                  "DALL-E-Bot-style's coverage on the same scenes (lower is better); single-goal distance, functional "
                  "accuracy and collision rate on the pipeline split; training seconds on the machine that ran it:", "",
                  markdown_table(["domain", "train data", "scenes", "coverage (m²)", "DALL-E-Bot-style",
                                  "benchmark coverage", "DALL-E-Bot-style, benchmark", "single-goal distance",
                                  "functional", "collision", "train s"], rows), *_scaling_verdicts(s), ""]


def _scaling_verdicts(s: Mapping) -> list[str]:
    """Returns one line per domain: at each size, ours against DALL-E-Bot-style on each test set by the
    paired Wilcoxon test of the per-scene coverage; descriptive (no verdict) where the study's file holds
    only means."""
    tests = scaling_tests(s)

    def sizes(points: Sequence[tuple[float, Mapping, dict | None]]) -> str:
        if not points:
            return "not measured"
        if any(t is None for _, _, t in points):
            return ("descriptive only, no verdict (this study's file holds means, not per-scene scores; ours / "
                    "DALL-E-Bot-style: " + ", ".join(f"{m:g}x {b['coverage']:.4f} / {b['dallebot_coverage']:.4f}"
                                                    for m, b, _ in points) + ")")
        return ", ".join(f"{m:g}x {_tested(t)}" for m, _, t in points)

    more = size_tests(s)

    def grows(pairs: Sequence[tuple[float, float, dict]]) -> str:
        if not pairs:
            return "not tested (no per-scene scores on the same scenes)"
        return ", ".join(f"{m1:g}x against {m0:g}x: {_tested(t, SIZE_WORDS, f'{m1:g}x')}" for m0, m1, t in pairs)

    lines = [f"- {d}: on the pipeline split {sizes(tests[(d, PIPELINE)])}; on the benchmark's layouts "
             f"{sizes(tests[(d, BENCHMARK)])}." for d in s["domains"]]
    lines += [f"- {d}, ours against ours with less data: on the pipeline split {grows(more[(d, PIPELINE)])}; on the "
              f"benchmark's layouts {grows(more[(d, BENCHMARK)])}." for d in s["domains"]]
    return lines + ["", "(Per size, the paired Wilcoxon test of ours against DALL-E-Bot-style over the scenes; between "
                    "successive sizes, of ours at the larger against ours at the smaller on the same scenes; one seed, "
                    "uncorrected.)"]


def _training_table(results: Sequence[DomainResults]) -> str:
    rows = []
    for r in results:
        for t in sorted(r.training, key=lambda t: (t.get("variant", ""), t.get("seed", 0))):
            rows.append([r.name, str(t.get("variant")), str(t.get("seed")), str(t.get("train_scenes")), str(t.get("steps")),
                         str(t.get("best_step")), _fmt(t.get("val_loss"), 3), str(t.get("stopped_by")),
                         _fmt(t.get("seconds"), 1)])
    return markdown_table(["domain", "variant", "seed", "train scenes", "steps", "best step", "best val loss",
                           "stopped by", "seconds"], rows)


def _dataset_table(results: Sequence[DomainResults]) -> str:
    rows = []
    for r in results:
        if r.dataset is None:
            rows.append([r.name, "missing", "", "", "", "", ""])
            continue
        variants = dict(r.dataset.get("variants", {}))
        if "test" in r.dataset:
            variants["test"] = r.dataset["test"]
        for v, s in variants.items():
            rows.append([r.name, v, _fmt(s.get("scenes")), _fmt(s.get("functional_accuracy"), 3),
                         _fmt(s.get("handedness_rate"), 3), _fmt(s.get("within_10deg_rate"), 3),
                         _fmt(s.get("diversity_m"), 3)])
    return markdown_table(["Domain", "variant", "scenes", "functional accuracy", "handedness rate",
                           "yaw within 10° of its rule", "diversity (m)"], rows)


SIMULATION_GAP = (
    "The paper's real-robot study (a UR10 with a suction cup and an Azure Kinect over a real dinner table, six scenes "
    "of rising complexity, judged by human raters) measures what this pipeline cannot: perception of real objects "
    "(our detector reads clean renders of primitive shapes), grasping real cutlery and crockery of varied shape, mass "
    "and friction (our objects are pybullet boxes and cylinders of fixed mass, picked by an ideal suction weld), the "
    "robot's reach and its own collisions with the arm, and whether people find a goal tidy (we score against layouts "
    "instead). Our execution numbers say that a goal can be reached by Algorithm 1 without knocking things over; they "
    "do not say a real robot would succeed as often.")


def render_report(results: Sequence[DomainResults], params: Mapping, studies: Mapping[str, dict],
                  claims: Sequence[Claim], code: Mapping[str, str] | None,
                  joint_seconds: Mapping[str, float] | None = None) -> str:
    """Returns the Markdown of reports/README.md. `code` is the stages' code now (studies.stage_code; None
    where dvc.yaml cannot be read), against which each study's recorded code is checked."""
    from lvdiffusor.reporting.studies import staleness

    stale = {name: staleness(study, code) for name, study in studies.items() if study}
    evaluated = _evaluated(results)
    out = ["# LVDiffusor: evaluation report", "",
           "Written by the `report` stage (`dvc repro`) from `reports/domains/<domain>/metrics.json` (stage `compare`), "
           "`dataset.json`, `detect.json`, `execution.json`, `train/` and `reports/studies/`. Every number below is "
           "measured by this pipeline; the only numbers from the paper are its Table I, marked as such.", ""]
    missing = [m for r in results for m in r.missing]
    if missing:
        out += ["Missing inputs: " + ", ".join(f"`reports/domains/{m}`" for m in missing) + ".", ""]
    out += _setup(results, params) + _drivers(params, studies, stale)
    out += ["## The claims against our measurements", "", claims_table(claims), "",
            tests_paragraph(results, studies, claims), ""]
    failing = [c for c in claims if c.holds is False]
    for c in claims:
        out.append(f"- *{c.text}* On {TEST_SETS.get(c.test_set, c.test_set)}: {_verdict(c)}. {c.evidence}.")
    out += ["", ("Where ours loses or a claim fails, it is said above as measured. "
                 f"{tuning_sentence()} {len(failing)} of {len(claims)} checks do not hold.") if failing else
            "Every checkable claim holds on these measurements.", ""]
    out += ["## Coverage score (the paper's coverage figure)", "", "![coverage](coverage.png)", ""]
    for name, what in TEST_SETS.items():
        out += [f"On {what} (m², mean ± 95% interval over seeds, of the raw goals: each method's goals as it emits "
                "them, before any repair; in brackets the scenes where ours is closer and the "
                f"Wilcoxon p, {SIGNIFICANCE_KEY}):", "", score_table(results, name)]
    out += behind_section(results, params)
    out += ["## Single-goal distance", "",
            "The mean (not the min) over the K goals of the same matching distance: the error a robot executing one "
            "goal meets. The coverage score's min over K forgives a method whose goals are right only now and then.", ""]
    for name, what in TEST_SETS.items():
        out += [f"On {what} (the same brackets and marks):", "", score_table(results, name, "goal_distance")]
    out += ["## Layouts a robot can place", "",
            "Functional accuracy / collision rate / out-of-workspace rate, mean over seeds, of every method's goals "
            "twice: raw (as the method emits them) and treated (the same goals after the goal repair that execution "
            "applies, offered to every method alike; in brackets the share of goals it changed). The repair moves a "
            "colliding goal to the nearest layout the rules reasoner's optimiser finds, so a treated goal also keeps "
            "the rules: the treated functional accuracy credits the repair, not the method, for the goals it changed. "
            "A collision is two boxes overlapping by more than 0.1 cm² that are not a stacking pair. The coverage of "
            "the treated goals is each method's `treated.coverage` in metrics.json.", ""]
    for name, what in TEST_SETS.items():
        out += [f"On {what}:", "", layout_table(results, name)]
    out += orientation_section(results)
    out += joint_section(evaluated, joint_seconds)
    dl = next((r for r in evaluated if r.name == TABLE_ONE_DOMAIN), None)
    if dl is not None:
        out += table_one_section(dl)
    out += ["## What the simulation leaves out", "", SIMULATION_GAP, ""]
    out += _scaling(studies, stale)
    out += refinement_section([(r.title, r.refine) for r in results], params.get("vlm", {}).get("errors"))
    out += ["## Datasets", "", _dataset_table(results)]
    out += ["## Training", "", f"The paper trains for {PAPER_TRAINING}. Ours, per model (seconds: the model's wall clock in "
            "its worker process on the machine that ran the stage; stage train runs a domain's models in up to "
            "twice as many processes as cores, 9 models on 2 cores in 3 (lvdiffusor.workers.balanced_workers), so "
            "a model's seconds include the time it shared a core, and their sum is more than the stage took):",
            "", _training_table(results)]
    out += ["## Execution (pybullet pick-and-place)", "", execution_intro(results, params), "", execution_table(results)]
    return "\n".join(out)


def current_code() -> dict[str, str] | None:
    """Returns the code of the stages the studies run as it is in this checkout now (studies.stage_code),
    None where this checkout has no readable dvc.yaml (the report then says it cannot compare)."""
    from lvdiffusor.config import repo_root
    from lvdiffusor.reporting.studies import StudyError, stage_code

    try:
        return stage_code(repo_root())
    except (StudyError, OSError):
        return None


def read_studies(folder: Path) -> dict[str, dict]:
    """Returns the studies in reports/studies/ (NAME.json), by name."""
    return {p.stem.replace("-", "_"): d for p in sorted(Path(folder).glob("*.json")) if (d := _read_json(p)) is not None}


def results_and_claims(folders: Mapping[str, Path], params: Mapping) -> tuple[list[DomainResults], list[Claim]]:
    """Returns every domain's results (titled by their metrics.json) and the claims checked on
    them: what the report, its figures and the README's blocks are rendered from."""
    results = load_results(folders)
    evaluated = _evaluated(results)
    if not evaluated:
        raise ReportError(f"no metrics.json for any of {list(folders)}; run the compare stage first")
    return results, check_claims({r.name: r.metrics for r in evaluated}, list(TEST_SETS))


def write_report(folders: Mapping[str, Path], reports: Path, params: Mapping, readme: Path | None = None) -> list[Claim]:
    """Returns the claims after writing reports/README.md, the figures, reports/headline.json and
    (when `readme` is given) the README's result blocks.

    `folders` maps every domain to its reports folder.
    """
    from lvdiffusor.io import write_json
    from lvdiffusor.reporting.studies import draw_studies

    results, claims = results_and_claims(folders, params)
    evaluated = _evaluated(results)
    titles = {r.name: _title(r) for r in results}
    files = ReportFiles(Path(reports))
    studies = read_studies(files.studies)
    coverage_chart({name: {r.name: {k: m["coverage"] for k, m in r.metrics["test_sets"][name]["methods"].items()}
                           for r in evaluated if name in r.metrics["test_sets"]} for name in TEST_SETS},
                   files.coverage_chart, titles)
    draw_studies(studies, files, titles)
    write_text(files.readme, render_report(results, params, studies, claims, current_code(),
                                           joint_train_seconds(files.folder / "joint" / "train")))
    write_json(files.headline, headline(results))
    if readme is not None:
        write_text(readme, sync_readme(readme, readme_blocks(results, claims)))
    return claims
