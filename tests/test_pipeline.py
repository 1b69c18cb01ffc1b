"""The whole chain through DVC under the smoke profile, in a temporary copy of the project."""

from __future__ import annotations

import json
import sqlite3

import pandas as pd
import pytest
from pipeline_repo import run

DOMAINS = ["office_lefthanded"]  # the smoke profile's domain_names
VARIANTS = ["full", "no_llm", "no_vlm"]
# The first test of the smoke group also carries the smoke repository's setup (one full smoke repro),
# which pytest-timeout counts with it: a wide margin for a loaded machine.
pytestmark = [pytest.mark.slow, pytest.mark.timeout(2400)]


def test_repro_produces_every_output(smoke_repo):
    for d in DOMAINS:
        assert (smoke_repo / "data" / d / "prompts.parquet").exists()
        assert any((smoke_repo / "data" / d / "images").glob("*.png"))
        assert (smoke_repo / "data" / d / "detections.parquet").exists()
        for v in VARIANTS:
            assert (smoke_repo / "data" / d / "dataset" / f"{v}.parquet").exists()
            assert (smoke_repo / "models" / d / v / "seed0.pt").exists()
        for name in ("metrics.json", "execution.json", "dataset.json", "detect.json", "eval/seed0.json"):
            json.loads((smoke_repo / "reports" / "domains" / d / name).read_text())
        metrics = json.loads((smoke_repo / "reports" / "domains" / d / "metrics.json").read_text())
        assert set(metrics["test_sets"]) == {"pipeline", "benchmark"}
        assert {"ours", "ours_unguided", "lookup", "dallebot", "rand_no_coll"} <= set(
            metrics["test_sets"]["benchmark"]["methods"])
    assert (smoke_repo / "reports" / "README.md").read_text().strip()
    headline = json.loads((smoke_repo / "reports" / "headline.json").read_text())
    assert set(headline["cs"]) == {"ol"}


def test_repro_again_is_a_no_op(smoke_repo):
    out = run(["dvc", "status"], smoke_repo).stdout
    assert "changed" not in out, out


# Keys a stage reads that do not change its outputs, so dvc.yaml rightly leaves them out: where MLflow
# logs the run, and the shard a process takes on outside `dvc repro` (null there; merged shards
# give the unsharded bytes, tests/test_sharding.py).
READ_NOT_DECLARED = ("tracking", "shard")


def test_every_params_key_a_stage_reads_is_declared(smoke_repo):
    """dvc.yaml's params of each stage cover every key its processes (workers included) resolved
    in the smoke repro, as tests/read_recorder recorded them: a key read but not declared is one
    whose edit `dvc repro` would not rerun the stage for."""
    from pipeline_repo import reads_dir, recorded_reads, stage_names

    from lvdiffusor.config import declared_params

    reads = {}
    for argv, keys in recorded_reads(reads_dir(smoke_repo)).items():
        if argv and argv[0].startswith("stages/"):
            stage = argv[0].removeprefix("stages/").removesuffix(".py")
            domain = argv[argv.index("--domain") + 1] if "--domain" in argv else None
            reads[f"{stage}@{domain}" if domain else stage] = (keys, domain)
    from lvdiffusor.jobs.code import STAGE as CODE_STAGE

    assert set(reads) == stage_names(smoke_repo, DOMAINS) - {CODE_STAGE}  # every stage ran and read params (code reads none)
    undeclared = {}
    for name, (keys, domain) in reads.items():
        declared = declared_params(name.split("@")[0], domain, dvc_yaml=smoke_repo / "dvc.yaml")
        missed = sorted(k for k in keys if not any(k == d or k.startswith(d + ".") for d in (*declared, *READ_NOT_DECLARED)))
        if missed:
            undeclared[name] = missed
    assert not undeclared, f"read but not declared in dvc.yaml: {undeclared}"
    # The recorder sees reads through models (fields), through the config and in workers.
    assert "train.lr" in reads["train@office_lefthanded"][0]
    assert "domains.office_lefthanded.workspace.width" in reads["evaluate@office_lefthanded"][0]
    assert "domains.office_lefthanded.kl_pairs" in reads["compare@office_lefthanded"][0]


def test_every_stage_logged_to_mlflow(smoke_repo):
    con = sqlite3.connect(smoke_repo / "mlflow.db")
    rows = con.execute(
        "select e.name, t.value from runs r join experiments e on r.experiment_id = e.experiment_id "
        "join tags t on t.run_uuid = r.run_uuid where t.key = 'stage'"
    ).fetchall()
    con.close()
    seen = {(e, s) for e, s in rows}
    for d in DOMAINS:
        for stage in ("prompts", "imagine", "detect", "refine", "imagine_text_only", "dataset",
                      "train_full", "train_no_llm", "train_no_vlm", "baselines", "evaluate", "compare", "execute"):
            assert (f"lvdiffusor-{d}", stage) in seen, (d, stage)


def test_dataset_schema_and_held_out_test_split(smoke_repo):
    for d in DOMAINS:
        frames = {v: pd.read_parquet(smoke_repo / "data" / d / "dataset" / f"{v}.parquet") for v in VARIANTS}
        test_ids = set(frames["full"].query("split == 'test'").scene_id)
        assert test_ids
        for v, df in frames.items():
            assert set(df.query("split == 'test'").scene_id) == test_ids
            assert not test_ids & set(df.query("split != 'test'").scene_id)
