"""The stages `refine` and `imagine_text_only` on small hand-made tables: their outputs are
exactly what dvc.yaml lists, in the schemas the dataset stage reads, and a replay miss ends the
stage with one line."""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys

import pandas as pd
import pytest
import yaml

from lvdiffusor.config import to_dict
from lvdiffusor.data import LAYOUT_SCHEMA, PROMPTS_SCHEMA, read_table, scenes_to_frame, write_table
from lvdiffusor.dataset_variants import SOURCE_SCHEMAS
from lvdiffusor.functional import is_functional
from lvdiffusor.llm.batch import DETECTIONS_SCHEMA, REFINED_SCHEMA, REJECTIONS_SCHEMA, TEXT_ONLY_SCHEMA, summary_line
from lvdiffusor.paths import Paths
from lvdiffusor.scene import Scene
from lvdiffusor.scene import SceneObject as O

DOMAIN = "dinner_lefthanded"


def load_stage(root, name):
    """Returns the job module of stage `name` (stages/<name>.py calls its main)."""
    return importlib.import_module(f"lvdiffusor.jobs.{name}")


def detected_scenes():
    meta = {"prompt": "Realistic photo of ...", "seed": 1, "image_path": "data/x.png", "vlm": "procedural", "detector": "pixels"}
    right_handed = [O("plate", 0.26, 0.26, 0.0, 0.0, 0.9), O("fork", 0.03, 0.18, -0.17, 0.0, 0.9),
                    O("knife", 0.02, 0.21, 0.16, 0.0, 0.9), O("knife", 0.02, 0.21, 0.3, 0.15, 0.3)]
    no_fork = [O("plate", 0.26, 0.26, 0.0, 0.0, 0.9), O("knife", 0.02, 0.21, -0.16, 0.0, 0.9)]
    fine = [O("plate", 0.26, 0.26, 0.0, 0.0, 0.9), O("fork", 0.03, 0.18, 0.17, 0.0, 0.9),
            O("knife", 0.02, 0.21, -0.16, 0.0, 0.9)]
    return [Scene("s0", right_handed, dict(meta)), Scene("s1", no_fork, dict(meta)), Scene("s2", fine, dict(meta))]


@pytest.fixture()
def workspace(tmp_path, root):
    shutil.copytree(root / "conf" / "llm" / "examples", tmp_path / "conf" / "llm" / "examples")
    paths = Paths(tmp_path, DOMAIN)
    split = {"s0": "train", "s1": "val", "s2": "test"}
    write_table(scenes_to_frame(detected_scenes(), DOMAIN, split, list(DETECTIONS_SCHEMA)[len(LAYOUT_SCHEMA):]), paths.detections,
                DETECTIONS_SCHEMA)
    prompts = pd.DataFrame([
        {"scene_id": sid, "domain": DOMAIN, "split": sp, "seed": 5, "prompt": "p",
         "requested": json.dumps({"plate": 1, "fork": 1, "knife": 1})}
        for sid, sp in split.items()
    ])
    write_table(prompts, paths.prompts, PROMPTS_SCHEMA)
    return paths


def test_the_output_schemas_are_the_ones_the_dataset_stage_reads():
    assert REFINED_SCHEMA == SOURCE_SCHEMAS["refined"]
    assert TEXT_ONLY_SCHEMA == SOURCE_SCHEMAS["text_only"]
    assert DETECTIONS_SCHEMA == SOURCE_SCHEMAS["detections"]


def test_the_stage_outputs_are_exactly_those_dvc_yaml_lists(root):
    stages = yaml.safe_load((root / "dvc.yaml").read_text())["stages"]
    assert stages["refine"]["do"]["outs"] == [
        "data/${item}/refined.parquet", "data/${item}/rejections.parquet", "data/${item}/transcripts.jsonl",
        {"llm_cache/${item}/refine": {"persist": True}}, {"reports/domains/${item}/refine.json": {"cache": False}}]
    assert stages["imagine_text_only"]["do"]["outs"] == [
        "data/${item}/text_only.parquet", "data/${item}/transcripts_text_only.jsonl",
        {"llm_cache/${item}/text_only": {"persist": True}}, {"reports/domains/${item}/text_only.json": {"cache": False}}]


def test_refine_writes_refined_rejections_transcripts_cache_and_metrics(workspace, root, params, dinner_left):
    stage = load_stage(root, "refine")
    cfg = to_dict(params.llm)
    m = stage.refine(cfg, dinner_left, workspace)
    refined = read_table(workspace.refined, REFINED_SCHEMA)
    assert sorted(refined["scene_id"].unique()) == ["s0", "s2"]
    assert dict(zip(refined["scene_id"], refined["split"])) == {"s0": "train", "s2": "test"}
    s0 = refined[refined.scene_id == "s0"]
    assert json.loads(s0["removed"].iloc[0])[0]["category"] == "knife"
    assert set(json.loads(s0["moved"].iloc[0])) == {"0", "1", "2"}
    assert set(s0["llm"]) == {"rules"} and set(s0["detector"]) == {"pixels"}
    rejections = read_table(workspace.rejections, REJECTIONS_SCHEMA)
    assert rejections.to_dict("records") == [
        {"scene_id": "s1", "domain": DOMAIN, "stage": "refine", "reason": "missing required object: fork"}]
    lines = workspace.transcripts.read_text().splitlines()
    assert [json.loads(line)["scene_id"] for line in lines] == ["s0", "s1", "s2"]
    assert len(list((workspace.llm_cache / "refine").glob("*.json"))) == 3
    report = json.loads((workspace.reports / "refine.json").read_text())
    assert report == m
    assert (m["scenes_in"], m["refined"], m["rejected"]) == (3, 2, 1)
    assert m["rejected_by_reason"] == {"missing required object: fork": 1}
    assert (m["cache_hits"], m["cache_misses"], m["reasks"]) == (0, 3, 0)
    assert m["functional_accuracy"] == 1.0 and m["collision_rate"] == 0.0
    assert m["mean_objects_removed"] == 0.5
    # s0 breaks the rules; s1 keeps those it can be checked on (it has no fork); s2 is fine.
    assert m["detected_functional_accuracy"] == pytest.approx(2 / 3, abs=1e-4)
    # The already fine scene s2 did not move; s0's fork and knife crossed the plate.
    assert m["mean_displacement_m"] == pytest.approx((0.34 + 0.32) / 6, abs=0.02)
    again = stage.refine(cfg, dinner_left, workspace)
    assert (again["cache_hits"], again["cache_misses"]) == (3, 0)


def test_imagine_text_only_writes_layouts_from_the_object_lists(workspace, root, params, dinner_left):
    stage = load_stage(root, "imagine_text_only")
    m = stage.imagine_text_only(to_dict(params.llm), dinner_left, workspace)
    table = read_table(workspace.text_only, TEXT_ONLY_SCHEMA)
    assert sorted(table["scene_id"].unique()) == ["s0", "s1", "s2"]
    assert set(table["seed"]) == {5} and set(table["llm"]) == {"rules"}
    # The same objects and the same seed give the same sizes and the same layout in every scene.
    xy = [g[["width", "height", "x", "y"]].to_numpy().tolist() for _, g in table.groupby("scene_id")]
    assert xy[0] == xy[1] == xy[2]
    from lvdiffusor.data import frame_to_scenes
    assert all(is_functional(s, dinner_left) for s in frame_to_scenes(table))
    assert m["accepted"] == 3 and m["rejected"] == 0
    assert len(workspace.text_only_transcripts.read_text().splitlines()) == 3
    assert len(list((workspace.llm_cache / "text_only").glob("*.json"))) == 1  # one request, three times


def test_a_replay_miss_ends_the_stage_with_one_line(workspace, root, params):
    cfg = to_dict(params)
    cfg["llm"]["cache"] = "replay"
    (workspace.root / "params.yaml").write_text(yaml.safe_dump(cfg))
    env = dict(os.environ, LVD_ROOT=str(workspace.root), LVD_TRACKING="0")
    out = subprocess.run([sys.executable, str(root / "stages" / "refine.py"), "--domain", DOMAIN,
                          "--params", str(workspace.root / "params.yaml")],
                         cwd=workspace.root, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0
    assert "no cached answer for scene s0" in out.stderr and "llm_cache/dinner_lefthanded/refine" in out.stderr
    assert not workspace.refined.exists()


def test_no_detections_give_empty_tables(workspace, root, params, dinner_left):
    stage = load_stage(root, "refine")
    empty = scenes_to_frame([], DOMAIN, {}, list(DETECTIONS_SCHEMA)[len(LAYOUT_SCHEMA):])
    write_table(empty, workspace.detections, DETECTIONS_SCHEMA)
    m = stage.refine(to_dict(params.llm), dinner_left, workspace)
    assert m["scenes_in"] == 0 and m["mean_displacement_m"] is None
    assert read_table(workspace.refined, REFINED_SCHEMA).empty and read_table(workspace.rejections, REJECTIONS_SCHEMA).empty
    assert workspace.transcripts.read_text() == "" and (workspace.llm_cache / "refine").is_dir()
    assert "0 scenes" in summary_line("refine", dinner_left.name, m)


def test_a_box_without_a_size_is_named(workspace, root, params, dinner_left):
    from lvdiffusor.data import SchemaError

    df = read_table(workspace.detections, DETECTIONS_SCHEMA)
    df.loc[df.index[4], "width"] = 0.0
    write_table(df, workspace.detections, DETECTIONS_SCHEMA)
    with pytest.raises(SchemaError, match=r"detections\.parquet: scene s1: column 'width' must be positive"):
        load_stage(root, "refine").refine(to_dict(params.llm), dinner_left, workspace)


def test_refine_through_the_openai_backend_and_the_served_reasoner(workspace, root, params, dinner_left, domains):
    from lvdiffusor.llm.server import serve

    srv = serve(list(domains.values()), port=0)
    try:
        cfg = {"_target_": "lvdiffusor.llm.client.OpenAIBackend", "name": "openai", "base_url": srv.base_url,
               "model": "lvd-rules", "api_key_env": None,
               "timeout": 10.0, "max_retries": 0, "temperature": 0.0, "seed": 0, "json_schema": True,
               "max_reasks": 2, "cache": "replay_or_call", "examples": "conf/llm/examples"}
        m = load_stage(root, "refine").refine(cfg, dinner_left, workspace)
    finally:
        srv.shutdown()
        srv.server_close()
    assert (m["refined"], m["rejected"], m["llm"]) == (2, 1, "openai:lvd-rules")
    refined = read_table(workspace.refined, REFINED_SCHEMA)
    assert set(refined["llm"]) == {"openai:lvd-rules"}
    embedded = Paths(workspace.root / "embedded", DOMAIN)
    shutil.copytree(workspace.data, embedded.data)
    shutil.copytree(workspace.root / "conf", embedded.root / "conf")
    load_stage(root, "refine").refine(to_dict(params.llm), dinner_left, embedded)
    same = read_table(embedded.refined, REFINED_SCHEMA)
    assert refined[["x", "y"]].to_numpy().tolist() == same[["x", "y"]].to_numpy().tolist()


def test_the_embedded_reasoner_gives_the_same_answers_in_parallel_processes(params, root, tmp_path):
    """refine and imagine_text_only answer their scenes in llm.workers processes: the same layouts,
    transcripts and cache entries as one process (each answer is seeded by its request alone)."""
    from lvdiffusor.domains import load_domain
    from lvdiffusor.llm import make_llm
    from lvdiffusor.llm.batch import MIN_PARALLEL, layout_prompts, refine_scenes
    from lvdiffusor.prompting import make_prompts

    domain = load_domain(params, "office_lefthanded")
    prompts = make_prompts(domain, 4242).head(MIN_PARALLEL + 8)
    runs = {}
    for workers in (1, 2):
        cache = tmp_path / f"cache{workers}"
        refiner = make_llm({**to_dict(params.llm), "workers": workers}, domain, cache_root=cache,
                           examples_dir=root / "conf/llm/examples")
        laid = layout_prompts(refiner, prompts)
        # The text-only layouts, moved off their places, are scenes to refine.
        moved = [Scene(s.id, [o.moved(o.x + 0.05, o.y) for o in s.objects], dict(s.meta)) for s in laid.scenes]
        refined = refine_scenes(refiner, moved)
        entries = sorted(p.name for p in cache.rglob("*.json"))
        runs[workers] = (laid.frame(TEXT_ONLY_SCHEMA), refined.frame(REFINED_SCHEMA), entries,
                         [{k: v for k, v in r.items() if k != "seconds"} for r in laid.transcript() + refined.transcript()])
    assert len(runs[1][0]["scene_id"].unique()) == MIN_PARALLEL + 8
    pd.testing.assert_frame_equal(runs[1][0], runs[2][0])
    pd.testing.assert_frame_equal(runs[1][1], runs[2][1])
    assert runs[1][2] == runs[2][2] and runs[1][3] == runs[2][3]
