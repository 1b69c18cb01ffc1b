"""Sharding the image stages: i/n parsing, selection, and a merge byte-identical to one run."""

from __future__ import annotations

import hashlib

import pandas as pd
import pytest
from pipeline_repo import make_repo, run

from lvdiffusor.jobs.sharding import Shard, ShardError, merge_metrics, shard_folders


def test_parse_and_select():
    assert Shard.parse("1/3") == Shard(1, 3)
    assert Shard.parse(None) is None and Shard.parse("null") is None
    for bad in ("3/3", "a/2", "1", "-1/2"):
        with pytest.raises(ShardError, match="expected i/n"):
            Shard.parse(bad)
    df = pd.DataFrame({"scene_id": [f"s{k}" for k in range(7)]})
    parts = [list(Shard(i, 3).select(df).scene_id) for i in range(3)]
    assert parts == [["s0", "s3", "s6"], ["s1", "s4"], ["s2", "s5"]]


def test_missing_shard_is_named(tmp_path):
    with pytest.raises(ShardError, match="1-of-2: shard missing or incomplete; run it with shard=1/2"):
        (Shard(0, 2).folder(tmp_path, "imagine")).mkdir(parents=True)
        (Shard(0, 2).folder(tmp_path, "imagine") / "shard.json").write_text("{}")
        shard_folders(tmp_path, "imagine", 2)


def test_merge_metrics_adds_counts():
    m = merge_metrics([{"images": 2, "vlm": "procedural", "mistakes": {"a": 1}},
                       {"images": 3, "vlm": "procedural", "mistakes": {"a": 2, "b": 1}}])
    assert m == {"images": 5, "vlm": "procedural", "mistakes": {"a": 3, "b": 1}}


def digest(folder):
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_two_local_shards_merge_to_the_same_bytes(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    repo = make_repo(tmp_path / "repo")
    d = "office_vanilla"
    data = repo / "data" / d
    run(["python", "stages/prompts.py", "--domain", d], repo)
    run(["python", "stages/imagine.py", "--domain", d], repo)
    run(["python", "stages/detect.py", "--domain", d], repo)
    whole = {**{f"images/{k}": v for k, v in digest(data / "images").items()},
             "vlm_truth.parquet": digest(data)["vlm_truth.parquet"],
             "detections.parquet": digest(data)["detections.parquet"]}
    for stage in ("imagine", "detect"):
        run(["python", f"stages/{stage}.py", "--domain", d, "-m", "shard=0/2,1/2", "hydra/launcher=joblib",
             "hydra.launcher.n_jobs=2", "profile=smoke"], repo, timeout=600)
        run(["python", f"stages/{stage}.py", "--domain", d, "--merge", "2"], repo)
    merged = {**{f"images/{k}": v for k, v in digest(data / "images").items()},
              "vlm_truth.parquet": digest(data)["vlm_truth.parquet"],
              "detections.parquet": digest(data)["detections.parquet"]}
    assert len(whole) > 3
    assert merged == whole
