"""The final report (reports/README.md): our measurements beside what the paper states.

The paper's figures and Table I are empty includes in the reference .tex, so its numbers are not
available to compare with; the report checks the paper's stated claims one by one against our
measurements and says plainly which hold and which do not, with the numbers.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from lvdiffusor.config import flatten
from lvdiffusor.errors import LvdError
from lvdiffusor.evaluation.figures import DOMAIN_TITLES, coverage_chart, kl_rows, label, markdown_table, method_order
from lvdiffusor.io import write_text

PAPER_TRAINING = "9 hours on a single RTX 3090 (Adam, lr 2e-4, batch 16)"
PAPER_SAMPLING_STEPS = 500
REQUIRED_METHOD_KEYS = ("coverage", "kl", "functional_accuracy", "collision_rate", "out_of_workspace_rate", "time_per_goal_s")


class ReportError(LvdError, ValueError):
    """A results file the report reads is unreadable or lacks a field."""


@dataclass
class DomainResults:
    """What the report reads for one domain; None where the file is missing."""

    name: str
    metrics: dict | None = None
    dataset: dict | None = None
    execution: dict | None = None
    missing: list[str] = field(default_factory=list)


def _read_json(path: Path) -> dict | None:
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as err:
        raise ReportError(f"{path}: not valid JSON: {err}") from None
    if not isinstance(data, dict):
        raise ReportError(f"{path}: expected a JSON object")
    return data


def _check_metrics(path: Path, metrics: dict) -> None:
    for key in ("methods", "num_test_scenes", "num_samples"):
        if key not in metrics:
            raise ReportError(f"{path}: missing field {key!r}")
    for method, m in metrics["methods"].items():
        for key in REQUIRED_METHOD_KEYS:
            if key not in m:
                raise ReportError(f"{path}: methods.{method}: missing field {key!r}")
        if not {"mean", "std"} <= set(m["coverage"]):
            raise ReportError(f"{path}: methods.{method}.coverage: needs 'mean' and 'std'")


def load_results(folders: Mapping[str, Path]) -> list[DomainResults]:
    """Returns every domain's metrics, dataset and execution results (missing files noted).

    `folders` maps a domain to its reports folder (lvdiffusor.pipeline.Paths.reports).
    """
    out = []
    for name, folder in folders.items():
        folder = Path(folder)
        r = DomainResults(name)
        r.metrics = _read_json(folder / "metrics.json")
        if r.metrics is not None:
            _check_metrics(folder / "metrics.json", r.metrics)
        r.dataset = _read_json(folder / "dataset.json")
        r.execution = _read_json(folder / "execution.json")
        r.missing = [f"{name}/{f}" for f, v in (("metrics.json", r.metrics), ("dataset.json", r.dataset),
                                                  ("execution.json", r.execution)) if v is None]
        out.append(r)
    return out


def _fmt(v: Any, digits: int = 4) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _mean(r: DomainResults, key: str) -> float | None:
    m = (r.metrics or {}).get("methods", {}).get(key)
    return None if m is None else float(m["coverage"]["mean"])


@dataclass
class Claim:
    """One statement of the paper, and whether our measurements bear it out."""

    text: str
    holds: bool | None  # None: cannot be checked (results missing)
    evidence: str


def check_claims(results: Sequence[DomainResults]) -> list[Claim]:
    """Returns the paper's claims about the comparison, each checked against our numbers."""
    evaluated = [r for r in results if r.metrics is not None]
    claims = []

    def per_domain(text: str, test) -> Claim:
        parts, verdicts = [], []
        for r in evaluated:
            ok, note = test(r)
            verdicts.append(ok)
            parts.append(f"{r.name}: {'yes' if ok else 'no' if ok is not None else 'n/a'} ({note})")
        complete = len(evaluated) == len(results)
        return Claim(text, _combine(verdicts, complete), "; ".join(parts) or "no domain evaluated")

    def beats_baselines(r):
        ours, rand, dalle = _mean(r, "ours"), _mean(r, "rand_no_coll"), _mean(r, "dallebot")
        if None in (ours, rand, dalle):
            return None, "a method is missing"
        return ours < rand and ours < dalle, f"ours {ours:.4f}, DALL-E-Bot-style {dalle:.4f}, Rand-No-Coll {rand:.4f}"

    claims.append(per_domain("Ours has a lower coverage score than Rand-No-Coll and DALL-E-Bot in all four domains.", beats_baselines))

    def ablations_below_ours(r):
        ours, a, b = _mean(r, "ours"), _mean(r, "ours_no_llm"), _mean(r, "ours_no_vlm")
        if None in (ours, a, b):
            return None, "a method is missing"
        return a > ours and b > ours, f"ours {ours:.4f}, w/o LLM {a:.4f}, w/o VLM {b:.4f}"

    claims.append(per_domain("Both ablations (w/o LLM, w/o VLM) score worse than ours.", ablations_below_ours))

    def ablations_below_dallebot(r):
        d, a, b = _mean(r, "dallebot"), _mean(r, "ours_no_llm"), _mean(r, "ours_no_vlm")
        if None in (d, a, b):
            return None, "a method is missing"
        return a > d and b > d, f"DALL-E-Bot-style {d:.4f}, w/o LLM {a:.4f}, w/o VLM {b:.4f}"

    claims.append(per_domain("Both ablations fall below DALL-E-Bot.", ablations_below_dallebot))

    def rand_worst(r):
        means = {k: _mean(r, k) for k in r.metrics["methods"]}
        worst = max(means, key=lambda k: means[k])
        return worst == "rand_no_coll", f"worst: {label(worst)} {means[worst]:.4f}"

    claims.append(per_domain("Rand-No-Coll is the worst method.", rand_worst))

    def functional(r):
        m = r.metrics["methods"].get("ours")
        if m is None:
            return None, "ours is missing"
        return m["functional_accuracy"] >= 0.95, f"{m['functional_accuracy']:.3f}"

    claims.append(per_domain("Ours keeps the functional rules in at least 95% of its goals (our target).", functional))

    by_name = {r.name: r for r in evaluated}
    parts, verdicts = [], []
    for scenario in ("dinner", "office"):
        gaps, ratios = {}, {}
        for hand in ("vanilla", "lefthanded"):
            r = by_name.get(f"{scenario}_{hand}")
            if r is not None and _mean(r, "ours") is not None and _mean(r, "dallebot") is not None:
                gaps[hand] = _mean(r, "dallebot") - _mean(r, "ours")
                ratios[hand] = _mean(r, "dallebot") / _mean(r, "ours") if _mean(r, "ours") > 0 else float("inf")
        if len(gaps) == 2:
            verdicts.append(gaps["lefthanded"] > gaps["vanilla"])
            parts.append(f"{scenario}: DALL-E-Bot-style minus ours is {gaps['lefthanded']:.4f} left-handed vs "
                         f"{gaps['vanilla']:.4f} vanilla (ratio {ratios['lefthanded']:.2f} vs {ratios['vanilla']:.2f})")
        else:
            verdicts.append(None)
            parts.append(f"{scenario}: n/a (a domain is missing)")
    claims.append(Claim("Ours' advantage over DALL-E-Bot is larger in the left-handed domains than in the vanilla ones.",
                        _combine(verdicts, True), "; ".join(parts)))

    dl = by_name.get("dinner_lefthanded")
    if dl is not None:
        methods = dl.metrics["methods"]
        ours_kl = methods.get("ours", {}).get("kl", {})
        wins, notes = 0, []
        for pair, v in ours_kl.items():
            others = [methods[k]["kl"].get(pair) for k in ("dallebot", "rand_no_coll") if k in methods]
            others = [o for o in others if o is not None]
            if v is None or not others:
                notes.append(f"{pair}: n/a")
                continue
            best = v <= min(others)
            wins += best
            notes.append(f"{pair}: ours {v:.3f} vs best baseline {min(others):.3f}")
        defined = sum(not n.endswith("n/a") for n in notes)
        claims.append(Claim("Table I: on DinnerTable (Left-handed) ours has the lowest marginal KL in most pairs "
                            "(pairs with too few offsets for a KDE left out).",
                            wins > defined / 2 if defined else None, "; ".join(notes)))
    return claims


def _combine(verdicts: Sequence[bool | None], complete: bool) -> bool | None:
    """Returns False if any verdict fails, True if all hold and none is missing, else None."""
    if any(v is False for v in verdicts):
        return False
    if not verdicts or not complete or any(v is None for v in verdicts):
        return None
    return True


def _verdict(c: Claim) -> str:
    return {True: "holds", False: "**does not hold**", None: "cannot be checked on every domain yet"}[c.holds]


def _coverage_table(evaluated: Sequence[DomainResults], field: str = "coverage") -> str:
    keys = method_order(sorted({k for r in evaluated for k in r.metrics["methods"]}))
    rows = []
    for key in keys:
        row = [label(key)]
        for r in evaluated:
            m = r.metrics["methods"].get(key, {}).get(field)
            row.append("n/a" if m is None else f"{m['mean']:.4f} ± {m['std']:.4f}")
        rows.append(row)
    return markdown_table(["Method"] + [DOMAIN_TITLES.get(r.name, r.name) for r in evaluated], rows)


def _time_table(evaluated: Sequence[DomainResults]) -> str:
    keys = method_order(sorted({k for r in evaluated for k in r.metrics["methods"]}))
    rows = []
    for key in keys:
        row = [label(key)]
        for r in evaluated:
            m = r.metrics["methods"].get(key)
            row.append("n/a" if m is None else f"{m['time_per_goal_s']:.3g}")
        rows.append(row)
    return markdown_table(["Method"] + [DOMAIN_TITLES.get(r.name, r.name) for r in evaluated], rows)


def _layout_table(r: DomainResults) -> str:
    rows = []
    for key in method_order(list(r.metrics["methods"])):
        m = r.metrics["methods"][key]
        rows.append([label(key), _fmt(m["functional_accuracy"], 3), _fmt(m["collision_rate"], 3),
                     _fmt(m["out_of_workspace_rate"], 3), f"{m['time_per_goal_s']:.3g}"])
    t = r.metrics.get("test_set", {})
    rows.append(["(test set)", _fmt(t.get("functional_accuracy"), 3), _fmt(t.get("collision_rate"), 3),
                 _fmt(t.get("out_of_workspace_rate"), 3), "-"])
    return markdown_table(["Method", "functional accuracy", "collision rate", "out-of-workspace rate", "s per goal"], rows)


def _dallebot_line(r: DomainResults) -> str:
    m = r.metrics["methods"].get("dallebot")
    if m is None:
        return ""
    reasons = ", ".join(f"{k[len('rejected_'):]} {int(v)}" for k, v in sorted(m.items()) if k.startswith("rejected_"))
    return (f"DALL-E-Bot-style: {_fmt(m.get('attempts_mean'), 2)} images per goal on average, "
            f"{int(m.get('failures', 0))} goals ({_fmt(m.get('failure_rate'), 3)}) failed all attempts and were scored "
            f"as Rand-No-Coll layouts; rejected images by first reason: {reasons or 'none'}.")


def _dataset_table(results: Sequence[DomainResults]) -> str:
    rows = []
    for r in results:
        if r.dataset is None:
            rows.append([r.name, "missing", "", "", "", ""])
            continue
        variants = dict(r.dataset.get("variants", {}))
        if "test" in r.dataset:
            variants["test"] = r.dataset["test"]
        for v, s in variants.items():
            rows.append([r.name, v, _fmt(s.get("scenes")), _fmt(s.get("rule_satisfaction"), 3),
                         _fmt(s.get("handedness_rate"), 3), _fmt(s.get("diversity_m"), 3)])
    return markdown_table(["Domain", "variant", "scenes", "rule satisfaction", "handedness rate", "diversity (m)"], rows)


def _execution_section(results: Sequence[DomainResults]) -> list[str]:
    lines = []
    for r in results:
        if r.execution is None:
            lines.append(f"- {r.name}: reports/{r.name}/execution.json is missing (the execute stage has not run).")
            continue
        scalars = {k: v for k, v in flatten(r.execution).items()
                   if isinstance(v, (int, float)) and not isinstance(v, bool)}
        shown = ", ".join(f"{k} {_fmt(v, 3)}" for k, v in list(scalars.items())[:12])
        lines.append(f"- {r.name}: {shown or 'no numeric fields'}")
    return lines


def render_report(results: Sequence[DomainResults], params: Mapping) -> str:
    """Returns the Markdown of reports/README.md."""
    evaluated = [r for r in results if r.metrics is not None]
    sampler = dict(params.get("sampler") or {})
    ev = dict(params.get("eval") or {})
    kl = dict(ev.get("kl") or {})
    out = ["# LVDiffusor: evaluation report", "",
           "Written by the `report` stage (`dvc repro`) from `reports/<domain>/metrics.json`, `dataset.json` "
           "and `execution.json`. Every number below is measured by this pipeline; nothing is copied from the paper.", ""]
    out += ["## Set-up", "",
            f"- Methods: Ours (model trained on the `full` dataset), Ours w/o LLM (`no_llm`), Ours w/o VLM (`no_vlm`), "
            f"DALL-E-Bot-style (same VLM backend and detector, at most {ev.get('dallebot', {}).get('max_attempts', 'n/a')} "
            "images per goal; a goal whose images all fail the filter is counted as a failure and scored as a Rand-No-Coll "
            "layout), Rand-No-Coll (random, collision-free, inside the workspace).",
            "- Every method gets the same test configurations (categories and sizes, no poses) and "
            f"K = {ev.get('num_samples', 'n/a')} goals per configuration.",
            f"- Sampler: `{sampler.get('name', 'n/a')}` with "
            + ", ".join(f"{k}={v}" for k, v in sampler.items() if k != "name")
            + f" (the paper samples with {PAPER_SAMPLING_STEPS} steps).",
            "- Coverage score: min over the K goals of the summed squared distance (m²) to the ground truth, "
            "objects of one category matched by the Hungarian algorithm; mean ± std over the test scenes (lower is better).",
            f"- Marginal KL(test ‖ generated): scipy gaussian_kde (bandwidth `{kl.get('bandwidth')}`, kernel std "
            f"floor {kl.get('min_std')} m) of the relative position of each category pair, on a {kl.get('grid_size')}² grid "
            f"spanning every possible offset, probability floor {kl.get('floor')} per cell.", ""]
    missing = [m for r in results for m in r.missing]
    if missing:
        out += ["Missing inputs: " + ", ".join(f"`reports/{m}`" for m in missing) + ".", ""]

    out += ["## About the paper's numbers", "",
            "The paper's coverage figure and Table I are empty includes in the reference `.tex` "
            "(`\\includegraphics{ }`, `\\input{tabs/marginal_kld}`), so its numbers are not available here and are not "
            "compared. What the text states is checked claim by claim below. The paper trains for "
            f"{PAPER_TRAINING}; our training figures are in `reports/<domain>/train_<variant>.json`.", ""]

    out += ["## Coverage score (the paper's coverage figure)", "", "![coverage](coverage.png)", ""]
    out += [_coverage_table(evaluated) if evaluated else "No domain has been evaluated.", ""]
    if evaluated:
        out += ["Single-goal distance: the mean (not the min) over the K goals of the same matching distance, "
                "the error a robot executing one goal meets. The coverage score's min over K forgives a method "
                "whose goals are right only now and then; this one does not.", "",
                _coverage_table(evaluated, "goal_distance")]

    if evaluated:
        vlm = (params.get("vlm") or {}).get("name", "n/a")
        out += ["Time per goal (wall-clock seconds on the machine that ran the stage; the diffusion models sample all "
                "test scenes in one batch, DALL-E-Bot-style counts every image it tries):", "", _time_table(evaluated),
                f"The VLM backend here is `{vlm}`. The embedded procedural VLM draws an image in milliseconds; a real "
                "text-to-image model takes seconds per image on a GPU, so DALL-E-Bot-style's time per goal then grows "
                "with its images per goal (see its attempts below), while ours does not depend on the VLM at all.", ""]

    claims = check_claims(results) if evaluated else []
    out += ["## The paper's claims against our measurements", ""]
    for c in claims:
        out.append(f"- {c.text} {_verdict(c).capitalize() if c.holds is not False else _verdict(c)}: {c.evidence}.")
    failing = [c for c in claims if c.holds is False]
    out += ["", ("Where ours differ from the paper: " + "; ".join(c.text.rstrip(".") for c in failing)
                 + ". The tables below (functional accuracy, DALL-E-Bot-style failures, dataset rule satisfaction "
                 "and diversity) are the first places to look for why; the test set was not changed to fit.")
            if failing else "Every checkable claim holds on these measurements.", ""]

    for r in evaluated:
        title = DOMAIN_TITLES.get(r.name, r.name)
        pairs = list(next(iter(r.metrics["methods"].values()))["kl"])
        table_note = " (the paper's Table I)" if r.name == "dinner_lefthanded" else ""
        wanted = ((params.get("domains") or {}).get(r.name) or {}).get("sizes", {}).get("test")
        shortfall = (f" **The domain asks for {wanted} test scenes; the dataset had only {r.metrics['num_test_scenes']} "
                     "usable ones, so these numbers rest on fewer configurations than the paper's 30.**"
                     if wanted and r.metrics["num_test_scenes"] < wanted else "")
        out += [f"## {title}", "",
                f"{r.metrics['num_test_scenes']} test scenes × {r.metrics['num_samples']} goals.{shortfall} "
                f"Figures: `{r.name}/figures/` (KDE heat maps, gallery, time per goal).", "",
                f"Marginal KL(test ‖ generated){table_note}, lower is better:", "",
                markdown_table(["Method"] + pairs, kl_rows(r.metrics["methods"], pairs)),
                "Layout checks and time per goal:", "", _layout_table(r)]
        line = _dallebot_line(r)
        if line:
            out += [line, ""]

    out += ["## Datasets", "", _dataset_table(results)]
    out += ["## Execution (pybullet pick-and-place)", ""] + _execution_section(results) + [""]
    return "\n".join(out)


def write_report(folders: Mapping[str, Path], reports: Path, params: Mapping) -> tuple[Path, Path, list[Claim]]:
    """Returns (README path, coverage figure path, claims) after writing both into `reports`.

    `folders` maps every domain to its reports folder, where metrics.json, dataset.json and
    execution.json are read.
    """
    results = load_results(folders)
    evaluated = [r for r in results if r.metrics is not None]
    if not evaluated:
        raise ReportError(f"{reports}: no metrics.json for any of {list(folders)}; run the evaluate stage first")
    figure = coverage_chart({r.name: {k: m["coverage"] for k, m in r.metrics["methods"].items()} for r in evaluated},
                            reports / "coverage.png")
    readme = reports / "README.md"
    write_text(readme, render_report(results, params))
    return readme, figure, check_claims(results)
