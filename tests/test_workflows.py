"""The researcher's workflows (issue 7), each as the README shows it, on the smoke repository:
dataset versions and diffs, queued sweeps compared with dvc exp show/diff, Hydra multirun."""

from __future__ import annotations

import json
import sqlite3
import time

import pytest
from pipeline_repo import run, stage_names

# The first test of the smoke group also carries the smoke repository's setup (one full smoke repro),
# which pytest-timeout counts with it: a wide margin for a loaded machine.
pytestmark = [pytest.mark.slow, pytest.mark.timeout(2400)]


def mlflow_runs(repo, stage: str) -> list[tuple[str, str]]:
    con = sqlite3.connect(repo / "mlflow.db")
    rows = con.execute(
        "select r.name, e.name from runs r join experiments e on r.experiment_id = e.experiment_id "
        "join tags t on t.run_uuid = r.run_uuid where t.key = 'stage' and t.value = ?",
        (stage,),
    ).fetchall()
    con.close()
    return rows


def _changed(repo) -> set[str]:
    return set(json.loads(run(["dvc", "status", "--json"], repo, timeout=300).stdout))


def test_dvc_status_marks_exactly_what_an_edit_affects(smoke_repo):
    """Issue 10's promise: after a repro, an edit marks the stages that read what it changed, and no others."""
    import yaml
    from test_declarations import ROOT, _pipeline_stages, import_closure

    assert _changed(smoke_repo) == set(), "the smoke repro leaves nothing to rerun"
    params = smoke_repo / "params.yaml"
    original = params.read_text()
    cfg = yaml.safe_load(original)
    cfg["domains"]["office_lefthanded"]["kl_pairs"] = cfg["domains"]["office_lefthanded"]["kl_pairs"][:1]
    params.write_text(yaml.safe_dump(cfg))
    try:
        assert _changed(smoke_repo) == {"compare@office_lefthanded"}  # only compare computes the divergences
    finally:
        params.write_text(original)

    domains = cfg["domain_names"]
    # scene.py, which every stage imports, and modules only some stages import. A code edit first
    # marks stage code, whose records (seconds to write) then mark the stages that import the module.
    for module in ("scene.py", "sim/planner.py"):
        path = smoke_repo / "src" / "lvdiffusor" / module
        code = path.read_text()
        readers = {name for name, script, _ in _pipeline_stages()
                   if ROOT / path.relative_to(smoke_repo) in import_closure(script)}
        expected = {s for s in stage_names(smoke_repo, domains) if s.split("@")[0] in readers}
        assert expected, module
        path.write_text(code + "\n# an edit\n")
        try:
            assert _changed(smoke_repo) == {"code"}, module
            run(["dvc", "repro", "code"], smoke_repo, timeout=300)
            assert _changed(smoke_repo) == expected, module
        finally:
            path.write_text(code)
            run(["dvc", "repro", "code"], smoke_repo, timeout=300)
        assert _changed(smoke_repo) == set(), module


def test_hydra_multirun_on_a_stage(smoke_repo):
    assert not [n for n, _ in mlflow_runs(smoke_repo, "prompts") if "-job" in n]
    run(["python", "stages/prompts.py", "--domain", "office_vanilla", "-m", "seed=3,4",
         "profile=smoke"], smoke_repo, timeout=300)
    jobs = [(n, e) for n, e in mlflow_runs(smoke_repo, "prompts") if "-job" in n]
    assert sorted(jobs) == [("prompts-job0", "lvdiffusor-office_vanilla"), ("prompts-job1", "lvdiffusor-office_vanilla")]
    run(["git", "checkout", "--", "."], smoke_repo)
    run(["dvc", "checkout", "-f"], smoke_repo, timeout=300)


def test_dataset_versions_diff(smoke_repo):
    run(["git", "tag", "data-v1"], smoke_repo)
    conf = smoke_repo / "conf" / "vlm" / "procedural.yaml"
    text = conf.read_text()
    assert "ignore_handedness: 0.8" in text
    conf.write_text(text.replace("ignore_handedness: 0.8", "ignore_handedness: 0.2"))
    run(["lvd", "params", "--write"], smoke_repo)  # the smoke repo's conf/ defaults to profile=smoke
    # The README runs a plain `dvc repro`; the chain up to the datasets keeps CI short.
    run(["dvc", "repro", "dataset@office_lefthanded"], smoke_repo, timeout=1500)
    run(["git", "add", "-A"], smoke_repo)
    run(["git", "commit", "-qm", "VLM follows handedness more often"], smoke_repo)

    diff = json.loads(run(["lvd", "data", "diff", "data-v1", "HEAD", "--json"], smoke_repo, timeout=300).stdout)
    assert diff, "the diff reports something"
    text = run(["lvd", "data", "diff", "data-v1", "HEAD"], smoke_repo, timeout=300).stdout
    assert "office_lefthanded" in text
    changed = json.loads(run(["dvc", "diff", "data-v1", "--json"], smoke_repo, timeout=300).stdout)
    assert any("office_lefthanded/dataset" in e["path"] for e in changed["modified"]), changed
    run(["dvc", "plots", "diff", "data-v1", "-o", "plots_diff"], smoke_repo, timeout=300)
    assert (smoke_repo / "plots_diff" / "index.html").exists()


def test_queued_sweep_compared(smoke_repo):
    # Each experiment retrains the smoke domains' models and writes the report and its headline metrics.
    run(["dvc", "exp", "run", "--queue", "-S", "train.lr=1e-4,5e-4", "report"], smoke_repo, timeout=300)
    run(["dvc", "queue", "start", "-j", "2"], smoke_repo)
    deadline = time.time() + 1200
    while time.time() < deadline:
        status = run(["dvc", "queue", "status"], smoke_repo).stdout
        if "Queued" not in status and "Running" not in status:
            break
        time.sleep(5)
    failed = [line.split()[0] for line in status.splitlines() if " Failed" in line]
    assert not failed, "\n".join(run(["dvc", "queue", "logs", task], smoke_repo, check=False).stdout[-3000:] for task in failed)
    show = json.loads(run(["dvc", "exp", "show", "--json"], smoke_repo, timeout=300).stdout)
    text = json.dumps(show)
    assert "0.0001" in text and "0.0005" in text
    assert "headline.json" in text
    table = run(["dvc", "exp", "show", "--only-changed", "--drop", "^(data|models|reports)/", "--no-pager"], smoke_repo,
                timeout=300, env={"COLUMNS": "200"}).stdout
    assert "cs.ol" in table and "…" not in table, table  # every changed column fits, none cut
    assert max(len(line) for line in table.splitlines()) <= 200, table
    exps = run(["dvc", "exp", "ls", "--name-only"], smoke_repo).stdout.split()
    assert len(exps) >= 2
    diff = run(["dvc", "exp", "diff", exps[0], exps[1]], smoke_repo).stdout
    assert "train.lr" in diff
    # queued runs executed in .dvc/tmp/exps logged to the main store, named by the experiment
    names = {n for n, _ in mlflow_runs(smoke_repo, "train_full")}
    assert any(n.startswith("train_full-") for n in names), names
