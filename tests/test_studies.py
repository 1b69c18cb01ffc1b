"""The studies' experiment handling: a point runs `dvc exp run --temp` with the experiment copy's
own src first on the path, is read back from its git ref, and is not run again once it exists on the
commit; the gaps, the figure and the report's paragraph come from what the refs hold.

`dvc` is replaced by a script on PATH that records its arguments and PYTHONPATH and commits a
metrics.json under refs/exps/, as DVC does; the real DVC experiment path is exercised by running
the study (README, reports/studies/README.md).
"""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
from pathlib import Path

import pytest

from lvdiffusor.paths import ReportFiles
from lvdiffusor.reporting import studies
from lvdiffusor.reporting.report import sweep_summary

ROOT = Path(__file__).resolve().parents[1]

DOMAINS = ["dinner_lefthanded", "office_lefthanded"]

FAKE_DVC = r"""#!/usr/bin/env bash
# Records the call, then commits reports/domains/D/metrics.json (and train/full_seed0.json, with the
# -S domains.D.sizes.train size) for each compare@D target under refs/exps/<sha[:2]>/<sha[2:]>/NAME.
set -euo pipefail
echo "$* | PYTHONPATH=$PYTHONPATH" >> "$FAKE_DVC_LOG"
name=""; value="0"; sizes=""; domains=""
while [ $# -gt 0 ]; do
  case "$1" in
    --name) name="$2"; shift 2;;
    -S) case "$2" in vlm.errors.*) value="${2#*=}";; domains.*.sizes.train=*) sizes="$sizes $2";; esac; shift 2;;
    compare@*) domains="$domains ${1#compare@}"; shift;;
    *) shift;;
  esac
done
[ "${FAKE_DVC_FAIL:-0}" = 1 ] && exit 3
head=$(git rev-parse HEAD)
tree=$(mktemp -d); idx="$tree.index"
GIT_INDEX_FILE=$idx git --work-tree="$tree" checkout HEAD -- .
for d in $domains; do
  mkdir -p "$tree/reports/domains/$d/train"
  python - "$tree/reports/domains/$d" "$value" "$d" "$sizes" <<'PY'
import json, sys
folder, v, d, sizes = sys.argv[1], float(sys.argv[2]), sys.argv[3], sys.argv[4]
n = int(dict(s.split("=") for s in sizes.split()).get(f"domains.{d}.sizes.train", 0))
off = 0.01 if d.startswith("office") else 0.0
noise = [0.001 * ((i * 7) % 5 - 2) for i in range(12)]  # the same per-scene wobble for every method
def block(shift, ids):
    cov = {"ours": 0.02 + off + (1.0 / n if n else 0.0), "dallebot": 0.02 + off + shift * v,
           "ours_no_llm": 0.03 + off, "ours_no_vlm": 0.025 + off}
    return {"methods": {k: {"coverage": {"mean": c}, "goal_distance": {"mean": 2 * c}, "functional_accuracy": {"mean": 0.9},
                            "collision_rate": {"mean": 0.0}} for k, c in cov.items()},
            "scene_ids": ids, "per_scene": {k: {"coverage": [c + e for e in noise]} for k, c in cov.items()}}
# the benchmark's scenes are the same at every point; the pipeline split is redrawn with the rates
json.dump({"test_sets": {"benchmark": block(0.1, [f"b{i}" for i in range(12)]),
                         "pipeline": block(0.2, [f"p{v:g}-{i}" for i in range(12)])}}, open(f"{folder}/metrics.json", "w"))
json.dump({"train_scenes": n, "seconds": 40.0, "steps": 2500}, open(f"{folder}/train/full_seed0.json", "w"))
PY
done
GIT_INDEX_FILE=$idx git --work-tree="$tree" add -A
t=$(GIT_INDEX_FILE=$idx git write-tree)
c=$(git commit-tree "$t" -p "$head" -m "exp $name")
git update-ref "refs/exps/${head:0:2}/${head:2}/$name" "$c"
"""


@pytest.fixture
def repo(tmp_path, monkeypatch):
    root = tmp_path / "repo"
    root.mkdir()
    env = {"GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t", "GIT_COMMITTER_NAME": "t", "GIT_COMMITTER_EMAIL": "t@t"}
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    subprocess.run(["git", "init", "-q"], cwd=root, check=True)
    (root / "params.yaml").write_text("seeds: [0]\n")
    (root / "conf" / "experiment").mkdir(parents=True)  # the paper's sizes, which the scaling study scales
    shutil.copy(ROOT / "conf" / "experiment" / "paper_sizes.yaml", root / "conf" / "experiment")
    subprocess.run(["git", "add", "-A"], cwd=root, check=True)
    subprocess.run(["git", "commit", "-qm", "base"], cwd=root, check=True)
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    dvc = bin_dir / "dvc"
    dvc.write_text(FAKE_DVC)
    dvc.chmod(dvc.stat().st_mode | stat.S_IXUSR)
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setenv("FAKE_DVC_LOG", str(tmp_path / "dvc.log"))
    monkeypatch.delenv("PYTHONPATH", raising=False)
    return root


RECORD = {"commit": "abc", "dirty": False, "code": {"compare": "c0de"}}


def _calls(repo: Path) -> list[str]:
    log = repo.parent / "dvc.log"
    return log.read_text().splitlines() if log.exists() else []


def test_error_rates_runs_each_point_once_and_reads_the_gaps_back(repo, tmp_path):
    result = studies.error_rates(repo, {"ignore_handedness": [0.0, 0.4, 0.8]}, 0, RECORD, DOMAINS)
    calls = _calls(repo)
    assert len(calls) == 3
    for call, v in zip(calls, ("0", "0.4", "0.8")):
        args, _, pythonpath = call.partition(" | PYTHONPATH=")
        assert pythonpath == "src"
        assert f"--name errors-ignore_handedness-{v}" in args and f"-S vlm.errors.ignore_handedness={v}" in args
        assert "-S seeds=[0]" in args and "compare@dinner_lefthanded compare@office_lefthanded" in args
    rows = result["rates"]["ignore_handedness"]
    assert [r["value"] for r in rows] == [0.0, 0.4, 0.8]
    for r in rows:
        assert r["gaps"]["benchmark"]["left_gap"] == pytest.approx(0.1 * r["value"])
        assert r["gaps"]["pipeline"]["left_gap"] == pytest.approx(0.2 * r["value"])
        assert r["gaps"]["benchmark"]["no_llm_gap"] == pytest.approx(0.01)
        assert r["gaps"]["benchmark"]["no_vlm_gap"] == pytest.approx(0.005)
        assert r["gaps"]["benchmark"]["vanilla_gap"] is None
        assert r["coverage"]["benchmark"]["office_lefthanded"]["ours"] == pytest.approx(0.03)

    again = studies.error_rates(repo, {"ignore_handedness": [0.0, 0.4, 0.8]}, 0, RECORD, DOMAINS)
    assert len(_calls(repo)) == 3, "points that exist on this commit must be read back, not run again"
    assert again["rates"] == result["rates"]

    text = sweep_summary(result)
    assert "on the benchmark layouts (0: +0.0000, 0.4: +0.0400, 0.8: +0.0800)" in text
    assert "on the pipeline layouts (0: +0.0000, 0.4: +0.0800, 0.8: +0.1600)" in text
    assert result["provenance"] == {d: RECORD for d in DOMAINS}
    # the verdicts are paired tests of the per-scene scores the points kept
    assert result["rates"]["ignore_handedness"][1]["per_scene"]["benchmark"]["dinner_lefthanded"]["scene_ids"][0] == "b0"
    assert ("`ignore_handedness` on the benchmark layouts of dinner_lefthanded: 0: no significant difference (a tie) "
            "(ours closer in 0/12, p 1), 0.4: ours beats DALL-E-Bot-style (ours closer in 12/12, p 0.00049)") in text
    assert "from 0 to 0.8 the per-scene gap grows (Wilcoxon, p 0.00049)" in text  # the benchmark: the same scenes
    assert "from 0 to 0.8 the per-scene gap grows (Mann-Whitney U, p 1.9e-06)" in text  # the pipeline: redrawn
    means_only = {**result, "rates": {k: [{**r, "per_scene": {}} for r in rows] for k, rows in result["rates"].items()}}
    described = sweep_summary(means_only)
    assert "These are descriptive only" in described and "beats" not in described and "grows" not in described
    pngs = studies.draw_studies({"error_rates": result}, ReportFiles(tmp_path / "figs"))
    assert (tmp_path / "figs" / "error_rates.png").stat().st_size > 5000 and len(pngs) == 2


def test_a_new_commit_runs_the_points_again(repo):
    studies.error_rates(repo, {"sloppy": [0.1]}, 0, RECORD, DOMAINS)
    (repo / "params.yaml").write_text("seeds: [0, 1]\n")
    subprocess.run(["git", "commit", "-qam", "next"], cwd=repo, check=True)
    studies.error_rates(repo, {"sloppy": [0.1]}, 0, {**RECORD, "commit": "def"}, DOMAINS)
    assert len(_calls(repo)) == 2


def test_a_failed_experiment_and_unknown_domains_are_named(repo, monkeypatch):
    with pytest.raises(studies.StudyError, match="office_left"):
        studies.error_rates(repo, {"sloppy": [0.1]}, 0, RECORD, ["office_left"])
    monkeypatch.setenv("FAKE_DVC_FAIL", "1")
    with pytest.raises(studies.StudyError, match=r"experiment errors-sloppy-0.1: .*exited with 3"):
        studies.error_rates(repo, {"sloppy": [0.1]}, 0, RECORD, DOMAINS)


def test_scaling_runs_each_multiplier_on_the_chosen_domains_and_reads_ours_and_dallebot_back(repo, tmp_path):
    from lvdiffusor.reporting.report import _scaling

    result = studies.scaling(repo, [1, 3], 0, RECORD, ["office_vanilla"])
    calls = _calls(repo)
    assert len(calls) == 2
    for call, m, n in zip(calls, ("1", "3"), (165, 495)):
        args = call.partition(" | PYTHONPATH=")[0]
        assert f"--name scaling-{m}x-office_vanilla" in args and f"-S domains.office_vanilla.sizes.train={n}" in args
        assert "-S seeds=[0]" in args and args.endswith("compare@office_vanilla")
        assert "dinner" not in args
    rows = result["domains"]["office_vanilla"]
    assert list(result["domains"]) == ["office_vanilla"]
    assert [(r["multiplier"], r["train_scenes"], r["requested"]) for r in rows] == [(1, 165, 165), (3, 495, 495)]
    assert rows[0]["coverage"] == pytest.approx(0.03 + 1 / 165) and rows[1]["dallebot_coverage"] == pytest.approx(0.03)
    assert rows[0]["goal_distance"] == pytest.approx(2 * rows[0]["coverage"]) and rows[0]["train_seconds"] == 40.0
    assert rows[1]["benchmark"]["coverage"] == pytest.approx(0.03 + 1 / 495)
    assert rows[1]["benchmark"]["dallebot_coverage"] == pytest.approx(0.03)
    studies.scaling(repo, [1, 3], 0, RECORD, ["office_vanilla"])
    assert len(_calls(repo)) == 2, "points that exist on this commit must be read back, not run again"
    lines = "\n".join(_scaling({"scaling": result}, {}))
    assert "| office_vanilla | 3x | 495 | 0.0320 | 0.0300 | 0.0320 | 0.0300 |" in lines and "benchmark" in lines
    # the fake's ours: 0.03 + 1/n against DALL-E-Bot-style's 0.03 in each of the 12 scenes: a significant loss
    assert rows[0]["per_scene"]["coverage"]["dallebot"][0] == pytest.approx(0.028)
    assert "- office_vanilla: on the pipeline split 1x ours loses to DALL-E-Bot-style (ours closer in 0/12, p 0.00049), " \
           "3x ours loses to DALL-E-Bot-style (ours closer in 0/12, p 0.00049); on the benchmark's layouts 1x ours " \
           "loses" in lines
    # a lower mean alone is not a win: DALL-E-Bot-style's mean made worse, its per-scene scores as they are
    result["domains"]["office_vanilla"][0]["benchmark"]["dallebot_coverage"] = 0.5
    assert "benchmark's layouts 1x ours loses to DALL-E-Bot-style" in "\n".join(_scaling({"scaling": result}, {}))
    # a study file of means only (written before per-scene scores were kept): described, no verdict
    for r in result["domains"]["office_vanilla"]:
        del r["per_scene"], r["benchmark"]["per_scene"]
    old = "\n".join(_scaling({"scaling": result}, {}))
    assert "on the pipeline split descriptive only, no verdict (this study's file holds means, not per-scene " \
           "scores; ours / DALL-E-Bot-style: 1x 0.0361 / 0.0300, 3x 0.0320 / 0.0300)" in old
    assert "beats" not in old and "loses" not in old
    studies.draw_studies({"scaling": result}, ReportFiles(tmp_path / "figs"))
    assert (tmp_path / "figs" / "scaling.png").stat().st_size > 5000
    with pytest.raises(studies.StudyError, match="office_left"):
        studies.scaling(repo, [1], 0, RECORD, ["office_left"])


def test_scaling_studies_of_one_domain_each_add_up_with_the_commit_each_ran_at():
    from lvdiffusor.reporting.report import _scaling

    row = {"multiplier": 1, "train_scenes": 165, "coverage": 0.04, "dallebot_coverage": 0.03}
    old = {"seed": 0, "commit": "aaaaaaaaaaaa", "multipliers": [1, 3], "domains": {"office_vanilla": [row]}}
    new = {"seed": 0, "commit": "bbbbbbbbbbbb", "multipliers": [1, 3], "commits": {"dinner_lefthanded": "bbbbbbbbbbbb"},
           "domains": {"dinner_lefthanded": [{**row, "train_scenes": 132}]}}
    merged = studies.merge_scaling(old, new)
    assert list(merged["domains"]) == ["office_vanilla", "dinner_lefthanded"]
    assert merged["commits"] == {"office_vanilla": "aaaaaaaaaaaa", "dinner_lefthanded": "bbbbbbbbbbbb"}
    text = "\n".join(_scaling({"scaling": merged}, {}))
    assert "domains run at commit office_vanilla aaaaaaaaaa, dinner_lefthanded bbbbbbbbbb" in text
    assert "| office_vanilla | 1x | 165 |" in text and "| dinner_lefthanded | 1x | 132 |" in text
    # a rerun of a domain replaces its rows; another seed or other multipliers are another figure
    again = studies.merge_scaling(merged, {**new, "domains": {"office_vanilla": [row]}, "commits": {"office_vanilla": "c" * 12}})
    assert again["commits"]["office_vanilla"] == "c" * 12 and len(again["domains"]["office_vanilla"]) == 1
    assert list(studies.merge_scaling(old, {**new, "seed": 1})["domains"]) == ["dinner_lefthanded"]
    assert list(studies.merge_scaling(old, {**new, "multipliers": [1]})["domains"]) == ["dinner_lefthanded"]
    assert "at commit bbbbbbbbbb; domains run: dinner_lefthanded" in "\n".join(_scaling({"scaling": new}, {}))


def test_read_at_names_the_ref_and_path_of_bad_json(repo):
    (repo / "bad.json").write_text("{not json")
    subprocess.run(["git", "add", "bad.json"], cwd=repo, check=True)
    subprocess.run(["git", "commit", "-qm", "bad"], cwd=repo, check=True)
    with pytest.raises(studies.StudyError, match="HEAD:bad.json: not valid JSON"):
        studies.read_at(repo, "HEAD", "bad.json")


DVC_YAML = """stages:
  code:
    cmd: python stages/code.py
    deps:
    - stages
    - src/lvdiffusor
    outs:
    - data/code
  make:
    foreach: [a, b]
    do:
      cmd: python stages/make.py --domain ${item}
      deps:
      - data/code/make.json
      outs:
      - data/${item}/made.json
  compare:
    foreach: [a, b]
    do:
      cmd: python stages/compare.py --domain ${item}
      deps:
      - data/code/compare.json
      - data/${item}
      outs:
      - reports/${item}/metrics.json:
          cache: false
  execute:
    foreach: [a, b]
    do:
      cmd: python stages/execute.py
      deps:
      - data/code/execute.json
      - data/${item}/made.json
  report:
    cmd: python stages/report.py
    deps:
    - data/code/report.json
    - reports
"""
SOURCES = {"stages/code.py": "", "stages/make.py": "import lvdiffusor.one\n", "stages/compare.py": "", "stages/execute.py": "",
           "stages/report.py": "", "src/lvdiffusor/__init__.py": "", "src/lvdiffusor/one.py": "# one\n"}


def test_the_code_a_study_measures_is_that_of_compare_and_the_stages_upstream(tmp_path):
    """A stage's code is its script and the modules it imports (what stage code records); stage code
    itself, which feeds every stage its record, is not a stage a study measures."""
    for f, text in SOURCES.items():
        (tmp_path / f).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / f).write_text(text or f"# {f}\n")
    (tmp_path / "dvc.yaml").write_text(DVC_YAML)
    assert studies.upstream_stages(tmp_path) == ["compare", "make"]  # not execute or report, which read, not feed
    before = studies.stage_code(tmp_path)
    assert set(before) == {"compare", "make"}
    (tmp_path / "stages/execute.py").write_text("# changed, and no point runs it\n")
    assert studies.stage_code(tmp_path) == before
    (tmp_path / "src/lvdiffusor/one.py").write_text("# changed\n")
    after = studies.stage_code(tmp_path)
    assert after["compare"] == before["compare"] and after["make"] != before["make"]
    assert studies.changed_stages({"code": before}, after) == ["make"]
    assert studies.staleness({"provenance": {"a": {"commit": "1234567890abcdef", "dirty": True, "code": before}}}, after) \
        == ("**Stale**: a measured at commit 1234567890 (with uncommitted changes); the code of stages make has changed "
            "since. Its numbers describe that code, not today's; rerun the study.")
    assert studies.staleness({"provenance": {"a": {"commit": "1", "dirty": False, "code": after}}}, after) is None
    assert "records no hash of the code" in studies.staleness({"commit": "1"}, after)
    (tmp_path / "src/lvdiffusor/one.py").unlink()
    assert studies.stage_code(tmp_path)["make"] not in (before["make"], after["make"])  # a missing module counts as missing
    (tmp_path / "dvc.yaml").write_text("stages: [")
    with pytest.raises(studies.StudyError, match="dvc.yaml: cannot read its stages"):
        studies.stage_code(tmp_path)


def test_provenance_records_the_commit_whether_the_tree_is_dirty_and_the_code(repo):
    (repo / "stages").mkdir()
    (repo / "stages" / "compare.py").write_text("# compare\n")
    (repo / "dvc.yaml").write_text("stages:\n  compare:\n    cmd: python stages/compare.py\n    deps:\n"
                                   "    - stages/compare.py\n")
    subprocess.run(["git", "add", "-A"], cwd=repo, check=True)
    subprocess.run(["git", "commit", "-qm", "stages"], cwd=repo, check=True)
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True, text=True).stdout.strip()
    clean = studies.provenance(repo)
    assert clean == {"commit": head, "dirty": False, "code": studies.stage_code(repo)}
    (repo / "stages" / "compare.py").write_text("# edited\n")
    dirty = studies.provenance(repo)
    assert dirty["dirty"] is True and dirty["commit"] == head and dirty["code"] != clean["code"]


def _size_point(m: float, ours: list[float], ids: list[str]) -> dict:
    per_scene = {"scene_ids": ids, "coverage": {"ours": ours, "dallebot": [0.1] * len(ours)}}
    mean = sum(ours) / len(ours)
    return {"multiplier": m, "train_scenes": int(100 * m), "coverage": mean, "dallebot_coverage": 0.1,
            "per_scene": per_scene, "benchmark": {"coverage": mean, "dallebot_coverage": 0.1, "per_scene": per_scene}}


def test_the_scaling_lines_test_each_size_against_the_one_below_it_on_the_same_scenes():
    from lvdiffusor.reporting.report import _scaling_verdicts, study_test_count

    ids = [f"s{i}" for i in range(12)]
    wobble = [0.001 * ((i * 7) % 5 - 2) for i in range(12)]
    one = [0.05 + e for e in wobble]
    three = [0.03 + e for e in wobble]  # better than 1x in every scene
    ten = [c + (0.0002 if i % 2 else -0.0002) for i, c in enumerate(three)]  # a small gap either way: a tie
    study = {"domains": {"d": [_size_point(1.0, one, ids), _size_point(3.0, three, ids), _size_point(10.0, ten, ids)]}}
    text = "\n".join(_scaling_verdicts(study))
    assert ("d, ours against ours with less data: on the pipeline split 3x against 1x: more data helps "
            "(3x closer in 12/12, p 0.00049), 10x against 3x: no significant difference (a tie) (10x closer in 6/12, p 1)"
            ) in text
    # 3 points x 2 test sets against DALL-E-Bot-style, and 2 steps x 2 test sets between the sizes
    assert study_test_count({"scaling": study}) == 6 + 4
    worse = {"domains": {"d": [_size_point(1.0, three, ids), _size_point(3.0, one, ids)]}}
    assert "3x against 1x: more data hurts (3x closer in 0/12" in "\n".join(_scaling_verdicts(worse))
    redrawn = {"domains": {"d": [_size_point(1.0, one, ids), _size_point(3.0, three, [f"t{i}" for i in range(12)])]}}
    assert "not tested (no per-scene scores on the same scenes)" in "\n".join(_scaling_verdicts(redrawn))
