"""lvd data diff: known answers on hand-made tables, and a diff between two revisions of a
temporary git + DVC repository read through dvc.api."""

from __future__ import annotations

import json
import subprocess
import time

import numpy as np
import pandas as pd
import pytest

from lvdiffusor.cli import main
from lvdiffusor.data import write_table
from lvdiffusor.dataset_variants import DATASET_SCHEMA
from lvdiffusor.dataset_versions import diff_tables, energy_distance_2d

DOMAIN = "dinner_vanilla"


def table(scenes: dict[str, list[tuple[str, float, float]]], variant: str = "full", split: str = "train") -> pd.DataFrame:
    """Returns a dataset variant frame of {scene_id: [(category, x, y), ...]}."""
    rows = []
    for sid, objs in scenes.items():
        for i, (cat, x, y) in enumerate(objs):
            rows.append({"scene_id": sid, "domain": DOMAIN, "split": split, "object_index": i, "category": cat,
                         "width": 0.03, "height": 0.03, "x": x, "y": y, "yaw": 0.0, "variant": variant, "source": "refined",
                         "prompt": f"prompt {sid}", "seed": 0, "image_path": "", "backends": "llm=rules",
                         "removed": "", "moved": ""})
    return pd.DataFrame(rows, columns=list(DATASET_SCHEMA))


BASE = {
    "s1": [("plate", 0.0, 0.0), ("fork", -0.2, 0.0), ("knife", 0.2, 0.0)],
    "s2": [("plate", 0.1, 0.0), ("fork", -0.1, 0.0), ("knife", 0.3, 0.0)],
    "s3": [("plate", -0.1, 0.0), ("fork", -0.3, 0.0)],
}
# s3 removed, s4 added, s1's fork moved 5 cm away from the user, s2's knife became a spoon.
CHANGED = {
    "s1": [("plate", 0.0, 0.0), ("fork", -0.2, 0.05), ("knife", 0.2, 0.0)],
    "s2": [("plate", 0.1, 0.0), ("fork", -0.1, 0.0), ("spoon", 0.3, 0.0)],
    "s4": [("plate", 0.0, 0.1), ("fork", -0.2, 0.1), ("knife", 0.2, 0.1)],
}


def test_diff_reports_the_turn_of_each_category_modulo_its_symmetry():
    """Knives turned 10 degrees (and a half turn, which is the same knife), plates turned any
    way (round): the knife's yaw shift is +10, the plate has none, and the turned objects are
    the knives."""
    a, b = table(BASE), table(BASE)
    knife = b["category"] == "knife"
    b.loc[knife, "yaw"] = np.radians(10.0) + np.array([0.0, np.pi])[: int(knife.sum())]
    b.loc[b["category"] == "plate", "yaw"] = 1.0
    d = diff_tables(a, b, {"knife": "pi", "plate": "full", "fork": "pi"})
    cats = {r["category"]: r for r in d["categories"]}
    assert cats["knife"]["yaw_shift_deg"] == pytest.approx(10.0, abs=1e-4)
    assert cats["plate"]["yaw_shift_deg"] is None and cats["fork"]["yaw_shift_deg"] == pytest.approx(0.0, abs=1e-9)
    assert d["objects"]["turned"] == int(knife.sum()) == 2
    # Without the symmetry (none), the half-turned knife counts as turned by 190 degrees too.
    assert diff_tables(a, b)["objects"]["turned"] == 2 + int((b["category"] == "plate").sum())


def test_diff_known_answer():
    d = diff_tables(table(BASE), table(CHANGED))
    assert d["scenes"] | {"per_split": None} == {"a": 3, "b": 3, "added": 1, "removed": 1, "added_ids": ["s4"],
                                                 "removed_ids": ["s3"], "per_split": None}
    # Objects: s3's two and s2's knife removed; s4's three and s2's spoon added; s1's fork moved.
    assert d["objects"] == {"a": 8, "b": 9, "added": 4, "removed": 3, "moved": 1, "turned": 0}
    cats = {r["category"]: r for r in d["categories"]}
    assert (cats["fork"]["a"], cats["fork"]["b"], cats["fork"]["delta"]) == (3, 3, 0)
    assert (cats["knife"]["delta"], cats["spoon"]["delta"]) == (0, 1)
    assert "mean_shift_x" not in cats["spoon"]  # absent from A: no shift to report
    # Fork x: A (-0.2, -0.1, -0.3), B (-0.2, -0.1, -0.2); y: A all 0, B (0.05, 0, 0.1).
    assert cats["fork"]["mean_shift_x"] == pytest.approx(0.1 / 3, abs=1e-6)
    assert cats["fork"]["mean_shift_y"] == pytest.approx(0.05, abs=1e-6)
    assert cats["fork"]["std_change_y"] == pytest.approx(np.std([0.05, 0, 0.1]), abs=1e-6)
    assert cats["plate"]["energy_distance"] > 0
    same = diff_tables(table(BASE), table(BASE))
    assert same["objects"]["added"] == same["objects"]["removed"] == same["objects"]["moved"] == 0
    assert all(r["energy_distance"] == pytest.approx(0.0, abs=1e-9) for r in same["categories"])


def test_energy_distance_matches_scipy_in_one_dimension():
    from scipy.stats import energy_distance

    rng = np.random.default_rng(1)
    a, b = rng.normal(size=40), rng.normal(0.5, 1.2, size=30)
    pad = lambda v: np.stack([v, np.zeros_like(v)], axis=1)
    assert energy_distance_2d(pad(a), pad(b)) == pytest.approx(energy_distance(a, b), rel=1e-9)


def test_cli_paths_table_and_json(tmp_path, capsys):
    a, b = tmp_path / "a" / "dataset", tmp_path / "b" / "dataset"
    write_table(table(BASE), a / "full.parquet", DATASET_SCHEMA)
    write_table(table(BASE, "no_vlm"), a / "no_vlm.parquet", DATASET_SCHEMA)
    write_table(table(CHANGED), b / "full.parquet", DATASET_SCHEMA)
    assert main(["data", "diff", str(a), str(b)]) == 0
    text = capsys.readouterr().out
    assert "== dinner_vanilla / full" in text and "added 1  removed 1" in text
    assert "== dinner_vanilla / no_vlm  (only in A)" in text
    assert main(["data", "diff", str(a / "full.parquet"), str(b / "full.parquet"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [(t["domain"], t["variant"]) for t in doc["tables"]] == [(DOMAIN, "full")]
    assert doc["tables"][0]["objects"]["moved"] == 1


def test_cli_bad_inputs_are_one_line(tmp_path, capsys):
    good = tmp_path / "full.parquet"
    write_table(table(BASE), good, DATASET_SCHEMA)
    assert main(["data", "diff", str(good), "no-such-thing"]) == 2
    err = capsys.readouterr().err.strip()
    assert "no-such-thing: neither a dataset path nor a git revision" in err and "\n" not in err
    df = table(BASE)
    df.loc[4, "x"] = np.nan
    bad = tmp_path / "nan.parquet"
    write_table(df, bad, DATASET_SCHEMA)
    assert main(["data", "diff", str(good), str(bad)]) == 2
    assert "nan.parquet: scene s2: column 'x' is not finite" in capsys.readouterr().err
    write_table(table(BASE), tmp_path / "noschema.parquet", {k: t for k, t in DATASET_SCHEMA.items() if k != "source"})
    assert main(["data", "diff", str(good), str(tmp_path / "noschema.parquet")]) == 2
    assert "noschema.parquet: missing column 'source'" in capsys.readouterr().err


def _sh(cmd: list[str], cwd, env) -> None:
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, f"{cmd}: {out.stderr}"


def test_diff_between_two_git_revisions(tmp_path, monkeypatch, capsys):
    """git init + dvc init, a DVC-tracked dataset folder committed twice; diff v1 HEAD via dvc.api."""
    from dvc.repo import Repo

    start = time.perf_counter()
    repo = tmp_path / "repo"
    repo.mkdir()
    monkeypatch.setenv("DVC_NO_ANALYTICS", "1")
    monkeypatch.setenv("LVD_ROOT", str(repo))
    monkeypatch.chdir(repo)
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path), "GIT_CONFIG_NOSYSTEM": "1"}
    _sh(["git", "init", "-q"], repo, env)
    _sh(["git", "config", "user.name", "LVD test"], repo, env)
    _sh(["git", "config", "user.email", "test@lvdiffusor.invalid"], repo, env)
    Repo.init(str(repo))
    folder = repo / "data" / DOMAIN / "dataset"
    write_table(table(BASE), folder / "full.parquet", DATASET_SCHEMA)
    with Repo(str(repo)) as dvc_repo:
        dvc_repo.add(str(folder))
    _sh(["git", "add", ".dvc", ".dvcignore", f"data/{DOMAIN}"], repo, env)
    _sh(["git", "commit", "-q", "-m", "dataset v1"], repo, env)
    _sh(["git", "tag", "v1"], repo, env)

    write_table(table(CHANGED), folder / "full.parquet", DATASET_SCHEMA)
    with Repo(str(repo)) as dvc_repo:
        dvc_repo.add(str(folder))
    _sh(["git", "add", f"data/{DOMAIN}"], repo, env)
    _sh(["git", "commit", "-q", "-m", "dataset v2"], repo, env)

    capsys.readouterr()  # what dvc's own messages printed
    assert main(["data", "diff", "v1", "HEAD", "--json", "--domain", DOMAIN]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert (doc["a"], doc["b"]) == ("v1", "HEAD")
    t = doc["tables"][0]
    assert (t["domain"], t["variant"]) == (DOMAIN, "full")
    assert t["scenes"]["added_ids"] == ["s4"] and t["scenes"]["removed_ids"] == ["s3"]
    assert t["objects"] == {"a": 8, "b": 9, "added": 4, "removed": 3, "moved": 1, "turned": 0}
    # A revision against the working tree's folder, as in the README workflow.
    assert main(["data", "diff", "v1", str(folder), "--variant", "full"]) == 0
    assert "added 1  removed 1" in capsys.readouterr().out
    assert main(["data", "diff", "v1", "HEAD", "--domain", "office_vanilla"]) == 2
    assert "revision v1: no dataset files data/office_vanilla/dataset/*.parquet" in capsys.readouterr().err
    assert time.perf_counter() - start < 60
