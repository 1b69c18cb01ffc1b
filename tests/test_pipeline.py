"""The whole chain through DVC under the smoke profile, in a temporary copy of the project."""

from __future__ import annotations

import json
import sqlite3

import pandas as pd
import pytest

from pipeline_repo import run

DOMAINS = ["dinner_vanilla", "office_lefthanded"]  # the smoke profile's domain_names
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
        assert {"ours", "ours_unguided", "lookup", "dallebot", "rand_no_coll"} <= set(metrics["test_sets"]["benchmark"]["methods"])
    assert (smoke_repo / "reports" / "README.md").read_text().strip()
    headline = json.loads((smoke_repo / "reports" / "headline.json").read_text())
    assert set(headline["cs"]) == {"dv", "ol"}


def test_repro_again_is_a_no_op(smoke_repo):
    out = run(["dvc", "status"], smoke_repo).stdout
    assert "changed" not in out, out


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
                      "train_full", "train_no_llm", "train_no_vlm", "evaluate", "compare", "execute"):
            assert (f"lvdiffusor-{d}", stage) in seen, (d, stage)


def test_dataset_schema_and_held_out_test_split(smoke_repo):
    for d in DOMAINS:
        frames = {v: pd.read_parquet(smoke_repo / "data" / d / "dataset" / f"{v}.parquet") for v in VARIANTS}
        test_ids = set(frames["full"].query("split == 'test'").scene_id)
        assert test_ids
        for v, df in frames.items():
            assert set(df.query("split == 'test'").scene_id) == test_ids
            assert not test_ids & set(df.query("split != 'test'").scene_id)
