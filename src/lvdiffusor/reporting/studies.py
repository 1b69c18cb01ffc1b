"""Studies that take many pipeline runs: each point is one DVC experiment, and the figures.

- `scaling`: the training sizes at 1x, 3x and 10x the paper's (969, 132, 165, 161), for every
  domain at once or the ones chosen; ours' coverage, single-goal distance, functional accuracy
  and collision rate on the pipeline's test split and on the benchmark's layouts (each with
  DALL-E-Bot-style's coverage on the same scenes), and the training time of the `full` model.
- `error_rates`: the procedural VLM's error rates (`vlm.errors.<rate>`), one value at a time, on
  the left-handed domains by default; how the left-handed gap (DALL-E-Bot-style minus ours) and the
  ablations' gaps respond, on both test sets (the benchmark's layouts do not move with the rates,
  the pipeline's split does).

A point is `dvc exp run --temp --name NAME -S key=value ... [targets]`: DVC runs it in a
temporary copy of the last commit plus the workspace's uncommitted changes, records it as an
experiment, and leaves the workspace alone. The stages import `lvdiffusor` from that copy
(PYTHONPATH=src, relative to the copy where each stage runs), not from the editable install,
so an edit made while a study runs does not leak into its points. Its files are read back from
the experiment's git commit (`git show <ref>:<path>`). A point whose experiment already exists
on the current commit is read back, not run again, so an interrupted study resumes. The study
writes reports/studies/NAME.json; the report stage draws it.

Each point keeps the per-scene coverage of every method (metrics.json's `per_scene`, one seed), so
that the report's verdicts on a study are paired tests, as on the pipeline's own results. Each
study records its provenance per domain (`provenance`): the commit it ran at, whether the work
tree was dirty, and a hash of the code of every stage its points run (`stage_code`: the .py deps
that dvc.yaml declares for `compare` and the stages upstream of it), so that the report can say
when the code has changed since.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from lvdiffusor.errors import LvdError
from lvdiffusor.names import BENCHMARK, ERROR_RATES, PIPELINE, SCALING
from lvdiffusor.paths import Paths, ReportFiles, code_records


class StudyError(LvdError, RuntimeError):
    """A study's experiment failed or its results cannot be read."""


def _git(root: Path, *args: str) -> str:
    out = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise StudyError(f"git {' '.join(args)}: {out.stderr.strip().splitlines()[-1] if out.stderr.strip() else out.returncode}")
    return out.stdout


def existing_experiment(root: Path, name: str) -> str | None:
    """Returns the git ref of experiment `name` on the current commit (refs/exps/xx/rest-of-sha/NAME), or None."""
    head = _git(root, "rev-parse", "HEAD").strip()
    refs = _git(root, "for-each-ref", "--format=%(refname)", f"refs/exps/{head[:2]}/{head[2:]}/{name}").split()
    return refs[0] if refs else None


def run_experiment(root: Path, name: str, overrides: Sequence[str], targets: Sequence[str] = ()) -> str:
    """Returns the git ref of experiment `name` on the current commit, running it with `dvc exp run --temp` first
    unless it exists."""
    ref = existing_experiment(root, name)
    if ref:
        print(f"experiment {name}: exists on this commit ({ref}), read back")
        return ref
    cmd = ["dvc", "exp", "run", "--temp", "--name", name, *[a for o in overrides for a in ("-S", o)], *targets]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(["src", *filter(None, [os.environ.get("PYTHONPATH")])])}
    proc = subprocess.run(cmd, cwd=root, env=env, check=False)
    if proc.returncode != 0:
        raise StudyError(f"experiment {name}: `{' '.join(cmd)}` exited with {proc.returncode}")
    ref = existing_experiment(root, name)
    if not ref:
        raise StudyError(f"experiment {name}: ran, but no refs/exps/.../{name} was recorded on this commit")
    return ref


# Every point runs `compare@D` (dvc exp run ... compare@D): the code it measures is that of compare and
# of every stage upstream of it in dvc.yaml.
STUDY_TARGET = "compare"
DVC_FILE = "dvc.yaml"
CODE_RECORDS = code_records(Path("")).as_posix()  # stage code's records: data/code


def _dvc_stages(root: Path) -> dict[str, dict]:
    """Returns dvc.yaml's stages, each its `do` block where it has a foreach, with ${item} as the domain "D"."""
    import yaml

    path = Path(root) / DVC_FILE
    try:
        stages = yaml.safe_load(path.read_text(encoding="utf-8"))["stages"]
    except (OSError, yaml.YAMLError, KeyError, TypeError) as err:
        raise StudyError(f"{path}: cannot read its stages: {err}") from None

    def paths(entries) -> list[str]:
        return [(next(iter(e)) if isinstance(e, dict) else str(e)).replace("${item}", "D") for e in entries or []]

    out = {}
    for name, body in stages.items():
        body = body.get("do", body)
        cmd = str(body.get("cmd", "")).split()
        out[name] = {"deps": [d for d in paths(body.get("deps")) if not _is_code_record(d)],
                     "outs": paths(body.get("outs")), "script": cmd[1] if len(cmd) > 1 else None}
    return out


def _is_code_record(dep: str) -> bool:
    """Whether `dep` is a record of stage `code` (data/code/...), which describes code, not data."""
    return dep == CODE_RECORDS or dep.startswith(CODE_RECORDS + "/")


def upstream_stages(root: Path, target: str = STUDY_TARGET) -> list[str]:
    """Returns `target` and every stage of dvc.yaml it depends on through the files one writes and
    another reads, sorted."""
    stages = _dvc_stages(root)
    if target not in stages:
        raise StudyError(f"{Path(root) / DVC_FILE}: no stage {target!r}")

    def feeds(out: str, dep: str) -> bool:
        return dep == out or dep.startswith(out + "/") or out.startswith(dep + "/")

    seen, todo = {target}, [target]
    while todo:
        deps = stages[todo.pop()]["deps"]
        for name, s in stages.items():
            if name not in seen and any(feeds(o, d) for o in s["outs"] for d in deps):
                seen.add(name)
                todo.append(name)
    return sorted(seen)


def stage_code(root: Path, target: str = STUDY_TARGET) -> dict[str, str]:
    """Returns, for `target` and each stage upstream of it, the sha256 of its code as it is in `root`
    now: its script and the modules the script may import (lvdiffusor.closure, what stage `code`
    records: their paths and bytes; a missing file counts as missing)."""
    from lvdiffusor.closure import stage_files

    root = Path(root)
    stages = _dvc_stages(root)
    out = {}
    for name in upstream_stages(root, target):
        h = hashlib.sha256()
        script = stages[name]["script"]
        files = stage_files(root / script, root) if script and (root / script).is_file() else [script or name]
        for dep in files:
            f = root / dep
            h.update(f"{dep}\0{hashlib.sha256(f.read_bytes()).hexdigest() if f.is_file() else 'missing'}\n".encode())
        out[name] = h.hexdigest()
    return out


def provenance(root: Path) -> dict:
    """Returns what a study records of the code it measures: the commit (git rev-parse HEAD), whether
    the work tree was dirty (git status shows a change) and `stage_code`."""
    return {"commit": _git(root, "rev-parse", "HEAD").strip(), "dirty": bool(_git(root, "status", "--porcelain").strip()),
            "code": stage_code(root)}


def changed_stages(record: Mapping, today: Mapping[str, str]) -> list[str]:
    """Returns the stages whose code hash in a study's provenance `record` differs from `today`'s
    (stage_code now), or that one of them lacks."""
    code = record.get("code") or {}
    return sorted(st for st in set(code) | set(today) if code.get(st) != today.get(st))


def staleness(study: Mapping, today: Mapping[str, str] | None) -> str | None:
    """Returns the report's line on a study whose code has changed since it ran (or that cannot say),
    None for a study measured on today's code. `today` is stage_code now (None: not measurable here)."""
    records = study.get("provenance")
    if not records:
        return ("Provenance unknown: this study's file records no hash of the code it measured (it predates that "
                "record), so it cannot say whether the code has changed since; rerun it to know.")
    if today is None:
        return f"Cannot compare with today's code: {DVC_FILE} is not readable here."
    stale = []
    for domain, rec in records.items():
        changed = changed_stages(rec, today)
        if changed:
            stale.append(f"{domain} measured at commit {str(rec.get('commit'))[:10]}"
                         f"{' (with uncommitted changes)' if rec.get('dirty') else ''}")
    if not stale:
        return None
    changed = sorted({st for rec in records.values() for st in changed_stages(rec, today)})
    return (f"**Stale**: {'; '.join(stale)}; the code of stages {', '.join(changed)} has changed since. Its numbers "
            "describe that code, not today's; rerun the study.")


def paper_train_sizes(root: Path | None = None) -> dict[str, int]:
    """Returns the paper's training size of each domain, as conf/experiment/paper_sizes.yaml (their
    one home) gives them."""
    from omegaconf import OmegaConf

    from lvdiffusor.config import repo_root

    block = OmegaConf.load((root or repo_root()) / "conf" / "experiment" / "paper_sizes.yaml")
    return {d: int(v["sizes"]["train"]) for d, v in block["domains"].items()}


def metrics_path(domain: str) -> str:
    """Returns the repository path of a domain's compare output."""
    return Paths(Path("."), domain).domain_reports.metrics.as_posix()


def read_at(root: Path, ref: str, path: str) -> dict:
    """Returns the JSON file `path` as committed in `ref`."""
    try:
        return json.loads(_git(root, "show", f"{ref}:{path}"))
    except json.JSONDecodeError as err:
        raise StudyError(f"{ref}:{path}: not valid JSON: {err}") from None


def _ours(metrics: Mapping, test_set: str = PIPELINE) -> dict:
    m = metrics["test_sets"][test_set]["methods"]["ours"]
    return {k: m[k]["mean"] for k in ("coverage", "goal_distance", "functional_accuracy", "collision_rate")}


def _dallebot_coverage(metrics: Mapping, test_set: str) -> float | None:
    return metrics["test_sets"][test_set]["methods"].get("dallebot", {}).get("coverage", {}).get("mean")


def per_scene(metrics: Mapping, test_set: str, methods: Sequence[str] | None = None) -> dict:
    """Returns {"scene_ids", "coverage": {method: per-scene coverage}} of one test set of a metrics.json
    (every method, or `methods`); {} where it holds no per-scene scores."""
    t = metrics["test_sets"][test_set]
    per = t.get("per_scene")
    if not per:
        return {}
    return {"scene_ids": list(t.get("scene_ids", [])),
            "coverage": {k: list(v["coverage"]) for k, v in per.items() if methods is None or k in methods}}


def scaling(root: Path, multipliers: Sequence[float], seed: int, record: Mapping,
            domains: Sequence[str] | None = None) -> dict:
    """Returns the scaling study's results after running one experiment per multiplier on `domains`
    (default: all four): ours on the pipeline's test split, and under "benchmark" on the benchmark's
    layouts, each with DALL-E-Bot-style's coverage on the same scenes and both per scene.
    `record` is the study's `provenance` (commit, dirty, code)."""
    domains = list(domains) if domains is not None else list(paper_train_sizes(root))
    _check_domains(domains)
    commit = record["commit"]
    out: dict = {"seed": seed, "commit": commit, "multipliers": list(multipliers), "domains": {d: [] for d in domains},
                 "commits": {d: commit for d in domains}, "provenance": {d: dict(record) for d in domains}}
    suffix = "" if set(domains) == set(paper_train_sizes(root)) else "-" + "-".join(domains)
    for m in multipliers:
        sizes = {d: int(round(paper_train_sizes(root)[d] * m)) for d in domains}
        ref = run_experiment(root, f"scaling-{m:g}x{suffix}",
                             [f"seeds=[{seed}]"] + [f"domains.{d}.sizes.train={n}" for d, n in sizes.items()],
                             [f"compare@{d}" for d in sizes])
        for d, n in sizes.items():
            train = read_at(root, ref, f"reports/domains/{d}/train/full_seed{seed}.json")
            metrics = read_at(root, ref, metrics_path(d))
            row = {"multiplier": m, "train_scenes": train["train_scenes"], "requested": n,
                   "train_seconds": train["seconds"], "steps": train["steps"], **_ours(metrics),
                   "dallebot_coverage": _dallebot_coverage(metrics, PIPELINE),
                   "per_scene": per_scene(metrics, PIPELINE, ("ours", "dallebot"))}
            if BENCHMARK in metrics["test_sets"]:  # the layouts no generator made: the same at every size
                row[BENCHMARK] = {**_ours(metrics, BENCHMARK), "dallebot_coverage": _dallebot_coverage(metrics, BENCHMARK),
                                  "per_scene": per_scene(metrics, BENCHMARK, ("ours", "dallebot"))}
            out["domains"][d].append(row)
    return out


def merge_scaling(previous: Mapping | None, new: Mapping) -> dict:
    """Returns `new` with the domains of `previous` that `new` did not run kept, each with the commit it
    ran at (`commits`), so that studies run one domain at a time add up in reports/studies/scaling.json.

    Kept only when both used the same seed and multipliers (the same figure); otherwise `new` alone."""
    if not previous or previous.get("seed") != new["seed"] or list(previous.get("multipliers", [])) != list(new["multipliers"]):
        return dict(new)
    old_commits = previous.get("commits") or {d: previous.get("commit") for d in previous.get("domains", {})}
    domains = {d: rows for d, rows in previous.get("domains", {}).items() if d not in new["domains"]}
    commits = {d: old_commits.get(d) for d in domains}
    # a kept domain without a record (run before studies recorded their code) stays without one: unknown
    old_records = previous.get("provenance") or {}
    records = {d: old_records.get(d) or {"commit": commits[d], "dirty": None, "code": {}} for d in domains}
    return {**new, "domains": {**domains, **new["domains"]}, "commits": {**commits, **new["commits"]},
            "provenance": {**records, **new.get("provenance", {})}}


def _check_domains(domains: Sequence[str]) -> None:
    unknown = sorted(set(domains) - set(paper_train_sizes()))
    if unknown or not domains:
        raise StudyError(f"--domains: expected some of {sorted(paper_train_sizes())}, got {list(domains)}")


def error_rates(root: Path, rates: Mapping[str, Sequence[float]], seed: int, record: Mapping,
                domains: Sequence[str]) -> dict:
    """Returns the error-rate sweep's results after running one experiment per rate and value on `domains`:
    each method's mean coverage, the gaps, and every method's per-scene coverage (`per_scene`: test set ->
    domain -> per_scene()). `record` is the study's `provenance` (commit, dirty, code)."""
    domains = list(domains)
    _check_domains(domains)
    out: dict = {"seed": seed, "commit": record["commit"], "domains": domains, "rates": {},
                 "provenance": {d: dict(record) for d in domains}}
    for rate, values in rates.items():
        rows = []
        for v in values:
            ref = run_experiment(root, f"errors-{rate}-{v:g}", [f"seeds=[{seed}]", f"vlm.errors.{rate}={v}"],
                                 [f"compare@{d}" for d in domains])
            per_set: dict = {}
            scenes: dict = {}
            for d in domains:
                metrics = read_at(root, ref, metrics_path(d))
                for test_set, block in metrics["test_sets"].items():
                    per_set.setdefault(test_set, {})[d] = {k: m["coverage"]["mean"] for k, m in block["methods"].items()}
                    if (ps := per_scene(metrics, test_set)):
                        scenes.setdefault(test_set, {})[d] = ps
            rows.append({"value": v, "coverage": per_set, "gaps": {t: gaps(c) for t, c in per_set.items()},
                         "per_scene": scenes})
        out["rates"][rate] = rows
    return out


def gaps(cov: Mapping[str, Mapping[str, float]]) -> dict:
    """Returns the mean over the left-handed (and the vanilla) domains of each method's coverage minus ours (None
    where no such domain was run)."""
    def mean_gap(hand: str, other: str) -> float | None:
        v = [c[other] - c["ours"] for d, c in cov.items() if d.endswith(hand) and other in c and "ours" in c]
        return float(np.mean(v)) if v else None

    return {"left_gap": mean_gap("lefthanded", "dallebot"), "vanilla_gap": mean_gap("vanilla", "dallebot"),
            "no_llm_gap": mean_gap("lefthanded", "ours_no_llm"), "no_vlm_gap": mean_gap("lefthanded", "ours_no_vlm")}


def _not_run(path: Path, command: str) -> Path:
    from lvdiffusor.reporting.figures import _figure, _save

    fig = _figure(5.0, 1.2)
    fig.text(0.5, 0.5, f"not run yet: {command}", ha="center", va="center", fontsize=9)
    return _save(fig, path)


def draw_studies(studies: Mapping[str, dict], files: ReportFiles, titles: Mapping[str, str] | None = None) -> list[Path]:
    """Returns the figures of the scaling and error-rate studies, drawn where `files` (the report's
    folder) puts them; a study that is missing gets a line saying how to run it."""
    from matplotlib.ticker import NullFormatter

    from lvdiffusor.reporting.figures import _figure, _save

    titles = titles or {}
    written = []
    s = studies.get(SCALING)
    if not s:
        written.append(_not_run(files.study_figure(SCALING), "lvd study scaling"))
    else:
        panels = [(None, "coverage", "coverage (m²), pipeline split"), (BENCHMARK, "coverage", "coverage (m²), benchmark"),
                  (None, "goal_distance", "single-goal distance (m²)"), (None, "functional_accuracy", "functional accuracy"),
                  (None, "collision_rate", "collision rate")]
        fig = _figure(13.5, 2.8)
        for k, (test_set, key, title) in enumerate(panels):
            ax = fig.add_subplot(1, len(panels), k + 1)
            for (d, rows), color in zip(s["domains"].items(), ("C0", "C1", "C2", "C3")):
                # x: the multiple of the paper's size, which the domains share (their scene counts,
                # in the table, differ and would crowd one axis)
                pts = [(r["multiplier"], r[test_set] if test_set else r) for r in rows if not test_set or test_set in r]
                if not pts:
                    continue
                xs = [m for m, _ in pts]
                ax.plot(xs, [v[key] for _, v in pts], marker="o", color=color, label=titles.get(d, d))
                dallebot = [v.get("dallebot_coverage") for _, v in pts]
                if key == "coverage" and None not in dallebot:
                    ax.plot(xs, dallebot, "--", color=color, lw=1, label=f"DALL-E-Bot-style, {titles.get(d, d)}")
            ax.set_xscale("log")
            ticks = sorted({r["multiplier"] for rows in s["domains"].values() for r in rows})
            ax.set_xticks(ticks, [f"{t:g}x" for t in ticks], fontsize=7)
            ax.xaxis.set_minor_formatter(NullFormatter())
            ax.tick_params(axis="y", labelsize=7)
            ax.set_xlabel("training data (x the paper's size)", fontsize=8)
            ax.set_title(title, fontsize=9)
            ax.grid(alpha=0.3)
            if k == 0:
                handles, labels = ax.get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=7, frameon=False)
        fig.subplots_adjust(bottom=0.3, wspace=0.35)
        written.append(_save(fig, files.study_figure(SCALING)))
    e = studies.get(ERROR_RATES)
    if not e:
        written.append(_not_run(files.study_figure(ERROR_RATES), "lvd study error-rates"))
    else:
        rates = list(e["rates"])
        fig = _figure(4.4 * len(rates), 3.6)
        for k, rate in enumerate(rates):
            ax = fig.add_subplot(1, len(rates), k + 1)
            rows = e["rates"][rate]
            for (key, name), color in zip((("left_gap", "DALL-E-Bot-style − ours"), ("no_llm_gap", "w/o LLM − ours"),
                                           ("no_vlm_gap", "w/o VLM − ours"),
                                           ("vanilla_gap", "DALL-E-Bot-style − ours (vanilla)")),
                                          ("C0", "C1", "C2", "C3")):
                for test_set, style in ((BENCHMARK, "-"), (PIPELINE, ":")):
                    pts = [(r["value"], r["gaps"][test_set][key]) for r in rows
                           if r["gaps"].get(test_set, {}).get(key) is not None]
                    if pts:
                        ax.plot(*zip(*pts), style, color=color, marker="o", ms=3,
                                label=f"{name}, {test_set} layouts" if k == 0 else None)
            ax.axhline(0.0, color="grey", lw=0.8)
            ax.set_xlabel(f"vlm.errors.{rate}", fontsize=8)
            if k == 0:
                ax.set_ylabel("coverage difference (m²), left-handed\n(above 0: ours is better)", fontsize=8)
            ax.grid(alpha=0.3)
        fig.legend(loc="lower center", ncol=3, fontsize=7, frameon=False)
        fig.subplots_adjust(bottom=0.3, wspace=0.25)
        written.append(_save(fig, files.study_figure(ERROR_RATES)))
    return written
