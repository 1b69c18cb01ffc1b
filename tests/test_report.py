"""Scoring, figures and the report, run on fake methods and small fake metrics files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lvdiffusor.evaluation import KLConfig, evaluate_methods
from lvdiffusor.evaluation.baselines import RandNoColl
from lvdiffusor.evaluation.figures import write_evaluation_figures
from lvdiffusor.evaluation.methods import DiffusionMethod, RandNoCollMethod
from lvdiffusor.evaluation.report import ReportError, check_claims, load_results, write_report
from lvdiffusor.evaluation.testset import load_test_scenes
from lvdiffusor.data import LAYOUT_SCHEMA, SchemaError, scenes_to_frame, write_table
from lvdiffusor.io import write_json
from lvdiffusor.scene import Scene, SceneObject

KL = KLConfig(grid_size=32, bandwidth="scott", min_std=0.005, floor=1e-6)
DOMAINS = ("dinner_vanilla", "dinner_lefthanded", "office_vanilla", "office_lefthanded")


def hand_scenes(n: int = 4) -> list[Scene]:
    scenes = []
    for i in range(n):
        dx = 0.01 * i
        scenes.append(Scene(f"t{i}", [
            SceneObject("plate", 0.26, 0.26, dx, 0.0),
            SceneObject("fork", 0.03, 0.18, -0.2 + dx, 0.01 * (i % 2)),
            SceneObject("knife", 0.02, 0.21, 0.2 + dx, -0.01 * (i % 3)),
            SceneObject("spoon", 0.04, 0.16, 0.26 + dx, 0.0),
        ]))
    return scenes


def near_truth(noise: float):
    """Returns a fake sample_goals: the ground truth (smuggled in by the test) plus noise."""
    truth = {s.id: s.positions() for s in hand_scenes()}

    def sample_goals(model, scenes, num_samples, solver, solver_cfg, seed):
        rng = np.random.default_rng(seed)
        return [truth[s.id][None] + rng.normal(0, noise, (num_samples, len(s), 2)) for s in scenes]

    return sample_goals


def test_evaluation_scores_figures_and_report(tmp_path, dinner, params):
    methods = [
        DiffusionMethod("ours", None, "heun", {}, near_truth(0.005)),
        DiffusionMethod("ours_no_llm", None, "heun", {}, near_truth(0.05)),
        RandNoCollMethod(RandNoColl(dinner)),
    ]
    ev = evaluate_methods(hand_scenes(), methods, dinner, num_samples=3, seed=0, kl_cfg=KL)
    m = ev.metrics["methods"]
    assert ev.metrics["num_test_scenes"] == 4 and ev.metrics["test_set"]["functional_accuracy"] == 1.0
    assert m["ours"]["coverage"]["mean"] < m["ours_no_llm"]["coverage"]["mean"] < m["rand_no_coll"]["coverage"]["mean"]
    assert m["ours"]["kl"]["Plate2Fork"] < m["rand_no_coll"]["kl"]["Plate2Fork"]
    assert m["rand_no_coll"]["collision_rate"] == 0.0 and m["rand_no_coll"]["out_of_workspace_rate"] == 0.0
    assert m["ours"]["functional_accuracy"] == 1.0
    assert all(v["time_per_goal_s"] > 0 for v in m.values())

    figures = tmp_path / "figures"
    written = write_evaluation_figures(ev, dinner, KL, figures, gallery_scenes=2)
    names = {p.name for p in written}
    assert {"kde_relative_positions.png", "gallery.png", "time_per_goal.png", "kl_table.md", "kl_table.csv",
            "coverage_per_scene.csv"} == names
    for p in written:
        if p.suffix == ".png":
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| Ours |" in (figures / "kl_table.md").read_text()
    assert (figures / "coverage_per_scene.csv").read_text().count("\n") == 1 + 3 * 4

    # The same metrics, written as the evaluate stage does, render into the report.
    folders = {}
    for d in DOMAINS:
        folders[d] = tmp_path / "reports" / d
        write_json(folders[d] / "metrics.json", dict(ev.metrics, domain=d))
    readme, figure, claims = write_report(folders, tmp_path / "reports", params)
    text = readme.read_text()
    assert figure.read_bytes()[:4] == b"\x89PNG"
    assert f"{m['ours']['coverage']['mean']:.4f} ± {m['ours']['coverage']['std']:.4f}" in text
    assert "dinner_vanilla/execution.json is missing" in text
    assert "not available here" in text
    assert "asks for 30 test scenes; the dataset had only 4" in text
    assert f"{m['ours']['goal_distance']['mean']:.4f} ± {m['ours']['goal_distance']['std']:.4f}" in text
    assert m["ours"]["goal_distance"]["mean"] >= m["ours"]["coverage"]["mean"]


def fake_metrics(ours: float, dallebot: float, rand: float, no_llm: float, no_vlm: float, fa: float = 1.0) -> dict:
    def method(cov, **extra):
        return {"coverage": {"mean": cov, "std": cov / 10}, "kl": {"Plate2Fork": cov * 10, "Plate2Knife": None},
                "functional_accuracy": fa, "collision_rate": 0.0, "out_of_workspace_rate": 0.0,
                "time_per_goal_s": 0.01, **extra}

    return {"num_test_scenes": 30, "num_samples": 10,
            "test_set": {"functional_accuracy": 1.0, "collision_rate": 0.0, "out_of_workspace_rate": 0.0},
            "methods": {"ours": method(ours), "ours_no_llm": method(no_llm), "ours_no_vlm": method(no_vlm),
                        "dallebot": method(dallebot, attempts_mean=2.5, failures=3, failure_rate=0.01,
                                           rejected_missing=40, rejected_overlap=12),
                        "rand_no_coll": method(rand)}}


def write_fakes(root: Path, values: dict) -> dict[str, Path]:
    folders = {}
    for d, v in values.items():
        folders[d] = root / d
        write_json(folders[d] / "metrics.json", fake_metrics(*v))
    write_json(root / "dinner_vanilla" / "dataset.json",
               {"variants": {"full": {"scenes": 1029, "rule_satisfaction": 0.99, "handedness_rate": 1.0, "diversity_m": 0.12}},
                "test": {"scenes": 30, "rule_satisfaction": 1.0}})
    write_json(root / "office_vanilla" / "execution.json", {"success_rate": 0.9, "episodes": 10})
    return folders


def test_report_from_fake_files_checks_each_claim(tmp_path, params):
    # Left-handed gaps (0.3 - 0.1, 0.5 - 0.2) exceed the vanilla ones (0.2 - 0.1, 0.3 - 0.2).
    values = {"dinner_vanilla": (0.1, 0.2, 0.9, 0.4, 0.5), "dinner_lefthanded": (0.1, 0.3, 0.9, 0.4, 0.5),
              "office_vanilla": (0.2, 0.3, 0.9, 0.4, 0.5), "office_lefthanded": (0.2, 0.5, 0.9, 0.6, 0.7)}
    folders = write_fakes(tmp_path, values)
    readme, _, claims = write_report(folders, tmp_path, params)
    assert all(c.holds is True for c in claims), [(c.text, c.holds, c.evidence) for c in claims]
    text = readme.read_text()
    assert "| Ours | 0.1000 ± 0.0100 | 0.1000 ± 0.0100 | 0.2000 ± 0.0200 | 0.2000 ± 0.0200 |" in text
    assert "| Ours | 1.000 | n/a |" in text  # KL table: Plate2Fork 10 x coverage, Plate2Knife undefined
    assert "the paper's Table I" in text
    assert "office_vanilla: episodes 10, success_rate 0.900" in text
    assert "dinner_lefthanded/execution.json is missing" in text
    assert "| dinner_vanilla | full | 1029 | 0.990 | 1.000 | 0.120 |" in text
    assert "rejected images by first reason: missing 40, overlap 12" in text
    assert "Every checkable claim holds" in text


def test_report_says_where_ours_differ(tmp_path, params):
    # Office vanilla: DALL-E-Bot beats ours, and ours breaks the rules too often.
    values = {"dinner_vanilla": (0.1, 0.2, 0.9, 0.4, 0.5), "dinner_lefthanded": (0.1, 0.3, 0.9, 0.4, 0.5),
              "office_vanilla": (0.3, 0.2, 0.9, 0.4, 0.5, 0.8), "office_lefthanded": (0.2, 0.5, 0.9, 0.6, 0.7)}
    readme, _, claims = write_report(write_fakes(tmp_path, values), tmp_path, params)
    by_text = {c.text: c for c in claims}
    beats = next(c for t, c in by_text.items() if t.startswith("Ours has a lower coverage"))
    assert beats.holds is False and "office_vanilla: no" in beats.evidence
    functional = next(c for t, c in by_text.items() if "95%" in t)
    assert functional.holds is False and "office_vanilla: no (0.800)" in functional.evidence
    assert "**does not hold**" in readme.read_text()
    assert "Where ours differ from the paper" in readme.read_text()


def test_missing_domain_makes_claims_uncheckable_not_true(tmp_path, params):
    folders = write_fakes(tmp_path, {"dinner_vanilla": (0.1, 0.2, 0.9, 0.4, 0.5)})
    folders["office_lefthanded"] = tmp_path / "office_lefthanded"
    claims = check_claims(load_results(folders))
    assert claims and all(c.holds is None for c in claims)


def test_malformed_metrics_name_the_file_and_field(tmp_path, params):
    bad = tmp_path / "dinner_vanilla" / "metrics.json"
    data = fake_metrics(0.1, 0.2, 0.9, 0.4, 0.5)
    del data["methods"]["ours"]["coverage"]
    write_json(bad, data)
    with pytest.raises(ReportError, match=r"dinner_vanilla/metrics.json: methods.ours: missing field 'coverage'"):
        write_report({"dinner_vanilla": bad.parent}, tmp_path, params)
    bad.write_text("{not json")
    with pytest.raises(ReportError, match="not valid JSON"):
        load_results({"dinner_vanilla": bad.parent})
    with pytest.raises(ReportError, match="no metrics.json"):
        write_report({"office_vanilla": tmp_path / "office_vanilla"}, tmp_path, params)


def test_test_scenes_must_agree_across_variants(tmp_path, dinner):
    scenes = hand_scenes(3)
    paths = {}
    for variant in ("full", "no_llm", "no_vlm"):
        paths[variant] = tmp_path / f"{variant}.parquet"
        train = [Scene(f"{variant}-train", scenes[0].objects)]
        df = scenes_to_frame(train + scenes, dinner.name, {**{s.id: "test" for s in scenes}, f"{variant}-train": "train"})
        write_table(df, paths[variant], LAYOUT_SCHEMA)
    loaded = load_test_scenes(paths)
    assert [s.id for s in loaded] == ["t0", "t1", "t2"]
    np.testing.assert_allclose(loaded[1].positions(), scenes[1].positions(), atol=1e-6)
    other = scenes_to_frame(scenes[:2], dinner.name, "test")
    write_table(other, paths["no_vlm"], LAYOUT_SCHEMA)
    with pytest.raises(SchemaError, match="no_vlm.parquet: test scenes differ"):
        load_test_scenes(paths)
