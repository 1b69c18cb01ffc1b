"""Scoring with one seed, the seeds put together, the figures, the claims and the report, run
on fake methods (the ground truth plus noise of known size)."""

from __future__ import annotations

import re

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from lvdiffusor.data import GOALS_SCHEMA, LAYOUT_SCHEMA, SchemaError, read_table, scenes_to_frame, write_table
from lvdiffusor.evaluation import KLConfig, aggregate_test_set, run_methods
from lvdiffusor.evaluation.aggregate import interval, paired_test, robust_ranking
from lvdiffusor.evaluation.baselines import RandNoColl
from lvdiffusor.evaluation.methods import DiffusionMethod
from lvdiffusor.evaluation.model_free import RandNoCollMethod
from lvdiffusor.evaluation.scoring import goals_frame, goals_from_frame
from lvdiffusor.evaluation.testset import load_test_scenes
from lvdiffusor.io import write_json
from lvdiffusor.jobs.compare import write_test_set_figures, write_time_chart
from lvdiffusor.reporting.claims import check_claims, outcome
from lvdiffusor.reporting.report import (
    ReportError,
    load_results,
    readme_blocks,
    results_and_claims,
    sync_readme,
    write_report,
)
from lvdiffusor.scene import Scene, SceneObject

KL = KLConfig(grid_size=64, bandwidth="scott", min_std=0.005, floor=1e-6)
DOMAINS = ("dinner_vanilla", "dinner_lefthanded", "office_vanilla", "office_lefthanded")


def hand_scenes(n: int = 8) -> list[Scene]:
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


def near_truth(noise: float, scenes: list[Scene]):
    """Returns a fake draw_goals: the ground truth (smuggled in by the test) plus noise, at yaw 0."""
    from types import SimpleNamespace

    truth = {s.id: s.positions() for s in scenes}

    def draw_goals(model, query, num_samples, solver, solver_cfg, seed):
        rng = np.random.default_rng(seed)
        xy = [truth[s.id][None] + rng.normal(0, noise, (num_samples, len(s), 2)) for s in query]
        return SimpleNamespace(positions=xy, yaws=[np.zeros(g.shape[:2]) for g in xy], nfe=1)

    return draw_goals


def methods_for(scenes, dinner, noises):
    return [DiffusionMethod(k, None, "heun", {}, near_truth(n, scenes)) for k, n in noises.items()] + \
        [RandNoCollMethod(RandNoColl(dinner))]


@pytest.fixture(scope="module")
def seeds_run(dinner):
    scenes = hand_scenes()
    methods = methods_for(scenes, dinner, {"ours": 0.004, "ours_no_llm": 0.03})
    runs = {seed: run_methods(scenes, methods, dinner, num_samples=3, seed=seed) for seed in (0, 1, 2)}
    return scenes, runs


def test_one_seed_scores_every_method_and_its_goals_round_trip(tmp_path, seeds_run):
    scenes, runs = seeds_run
    run = runs[0]
    assert set(run.scores) == {"ours", "ours_no_llm", "rand_no_coll"}
    ours, rand = run.scores["ours"], run.scores["rand_no_coll"]
    assert len(ours.coverage) == len(scenes) and np.mean(ours.coverage) < np.mean(rand.coverage)
    assert all(c <= g for c, g in zip(ours.coverage, ours.goal_distance))  # min over K <= mean over K
    assert rand.rates["collision_rate"] == 0.0 and rand.rates["out_of_workspace_rate"] == 0.0
    path = tmp_path / "goals.parquet"
    write_table(goals_frame({"pipeline": run}), path, GOALS_SCHEMA)
    back = goals_from_frame(read_table(path, GOALS_SCHEMA), {"pipeline": scenes})["pipeline"]
    for key in run.goals:
        for a, b in zip(run.goals[key], back[key]):
            np.testing.assert_allclose(a, b, atol=1e-6)


def test_intervals_paired_tests_and_the_divergence_sensitivity(dinner, seeds_run):
    scenes, runs = seeds_run
    t = aggregate_test_set(scenes, dinner, {s: r.scores for s, r in runs.items()}, {s: r.goals for s, r in runs.items()}, KL)
    ours = t["methods"]["ours"]
    seed_means = [float(np.mean(runs[s].scores["ours"].coverage)) for s in (0, 1, 2)]
    assert ours["coverage"]["seeds"] == pytest.approx(seed_means)
    assert ours["coverage"]["mean"] == pytest.approx(np.mean(seed_means))
    assert ours["coverage"]["ci95"] == pytest.approx(4.302653 * np.std(seed_means, ddof=1) / np.sqrt(3), rel=1e-5)
    vs = ours["vs"]["rand_no_coll"]["coverage"]
    assert vs["wins"] == len(scenes) and vs["significant"] and vs["p"] < 0.05
    assert t["methods"]["rand_no_coll"]["vs"]["ours"]["coverage"]["losses"] == len(scenes)
    assert ours["kl"]["Plate2Fork"]["mean"] < t["methods"]["rand_no_coll"]["kl"]["Plate2Fork"]["mean"]
    assert 0 <= ours["js"]["Plate2Fork"]["mean"] <= np.log(2) + 1e-9
    assert len(t["sensitivity"]["kl"]) == 9 and len(t["sensitivity"]["js"]) == 3
    assert robust_ranking(t["sensitivity"]["js"], "Plate2Fork") is True
    assert t["reference"]["functional_accuracy"] == 1.0


def test_a_method_of_fewer_seeds_is_aggregated_over_its_own(dinner, seeds_run):
    """An ablation evaluated with the first seed only (ablation_seed_count 1): its scores are that
    seed's, without an interval, while ours keeps all three; the paired test uses each one's own."""
    scenes, runs = seeds_run
    scores = {s: dict(r.scores) for s, r in runs.items()}
    goals = {s: dict(r.goals) for s, r in runs.items()}
    for s in (1, 2):
        del scores[s]["ours_no_llm"], goals[s]["ours_no_llm"]
    t = aggregate_test_set(scenes, dinner, scores, goals, KL)
    abl, ours = t["methods"]["ours_no_llm"], t["methods"]["ours"]
    assert abl["seeds"] == [0] and ours["seeds"] == [0, 1, 2]
    assert abl["coverage"] == {"mean": pytest.approx(float(np.mean(runs[0].scores["ours_no_llm"].coverage))),
                               "ci95": None, "seeds": [pytest.approx(float(np.mean(runs[0].scores["ours_no_llm"].coverage)))],
                               "scene_std": pytest.approx(float(np.std(runs[0].scores["ours_no_llm"].coverage)))}
    assert ours["coverage"]["ci95"] is not None
    np.testing.assert_allclose(t["per_scene"]["ours_no_llm"]["coverage"], runs[0].scores["ours_no_llm"].coverage)
    np.testing.assert_allclose(t["per_scene"]["ours"]["coverage"],
                               np.mean([runs[s].scores["ours"].coverage for s in (0, 1, 2)], axis=0))
    assert ours["vs"]["ours_no_llm"]["coverage"]["wins"] + ours["vs"]["ours_no_llm"]["coverage"]["losses"] > 0
    assert list(t["methods"]) == ["ours", "ours_no_llm", "rand_no_coll"]


def test_the_set_up_names_the_ablations_seeds_where_they_have_fewer():
    from lvdiffusor.reporting.report import _seeds_line

    def metrics(ablation_seeds):
        return {"seeds": [0, 1, 2], "test_sets": {"pipeline": {"methods": {
            "ours": {"seeds": [0, 1, 2]}, "ours_no_llm": {"seeds": ablation_seeds}, "ours_no_vlm": {"seeds": ablation_seeds}}}}}

    assert "except the ablations (w/o LLM, w/o VLM): trained and evaluated with seeds [0] only" in _seeds_line(metrics([0]))
    assert "except" not in _seeds_line(metrics([0, 1, 2]))
    assert _seeds_line(metrics([0, 1, 2])).startswith("- Seeds [0, 1, 2]: one model of each dataset variant per seed")


def test_a_table_row_names_the_seeds_of_a_method_that_has_fewer():
    from types import SimpleNamespace

    from lvdiffusor.reporting.report import row_label

    def domain(ablation_seeds):
        return SimpleNamespace(metrics={"seeds": [0, 1, 2], "test_sets": {"pipeline": {"methods": {
            "ours": {"seeds": [0, 1, 2]}, "ours_no_llm": {"seeds": ablation_seeds}}}}})

    assert row_label([domain([0])], "pipeline", "ours_no_llm") == "Ours w/o LLM (seed 0)"
    assert row_label([domain([0, 1])], "pipeline", "ours_no_llm") == "Ours w/o LLM (seeds 0, 1)"
    assert row_label([domain([0]), domain([0, 1])], "pipeline", "ours_no_llm") == "Ours w/o LLM (seeds 0 / 0, 1)"
    assert row_label([domain([0, 1, 2])], "pipeline", "ours_no_llm") == "Ours w/o LLM"
    assert row_label([domain([0])], "pipeline", "ours") == "Ours"
    assert row_label([domain([0])], "pipeline", "dallebot") == "DALL-E-Bot-style"  # not evaluated here


def test_interval_and_paired_test_edge_cases():
    assert interval([0.5]) == {"mean": 0.5, "ci95": None, "seeds": [0.5]}
    tie = paired_test([1.0, 2.0], [1.0, 2.0])
    assert tie["p"] == 1.0 and tie["ties"] == 2 and not tie["significant"]
    few = paired_test([0.1, 0.2, 0.3], [0.2, 0.3, 0.4])  # three wins cannot reach p < 0.05
    assert few["wins"] == 3 and not few["significant"]


_BLOCKS: dict[tuple, dict] = {}


def _test_set_block(dinner, scale: tuple) -> dict:
    """Returns the aggregated test set of fake methods with noise `scale` ((method, noise) pairs),
    computed once per scale in this module: the domains and tests that share a scale share it."""
    if scale not in _BLOCKS:
        scenes = hand_scenes(20)  # enough scenes for a clear win to survive Holm's correction over the table
        methods = methods_for(scenes, dinner, dict(scale))
        runs = {s: run_methods(scenes, methods, dinner, 3, s) for s in (0, 1)}
        _BLOCKS[scale] = aggregate_test_set(scenes, dinner, {s: r.scores for s, r in runs.items()},
                                            {s: r.goals for s, r in runs.items()}, KL)
    return copy.deepcopy(_BLOCKS[scale])


def write_domain_metrics(root: Path, dinner, scale: dict[str, dict[str, float]]) -> dict[str, Path]:
    """Writes each domain's metrics.json from fake methods whose noise is `scale[domain][method]`."""
    folders = {}
    for d in DOMAINS:
        t = _test_set_block(dinner, tuple(sorted(scale[d].items())))
        folders[d] = root / d
        write_json(folders[d] / "metrics.json", {"domain": d, "seeds": [0, 1], "num_samples": 3,
                                                  "test_sets": {"pipeline": t, "benchmark": t}})
    full = {"scenes": 1029, "functional_accuracy": 0.99, "handedness_rate": 1.0, "no_overlap_rate": 1.0,
            "diversity_m": 0.12, "split_scenes": {"train": 969, "val": 60, "test": 30}, "source_scenes": 1100,
            "objects_per_scene": {"mean": 5.2, "min": 3, "max": 8}}
    write_json(root / "dinner_vanilla" / "dataset.json",
               {"variants": {"full": full}, "dropped": {"full": {"outside_workspace": 2}},
                "test": {"scenes": 30, "functional_accuracy": 1.0}})
    write_json(root / "office_vanilla" / "execution.json",
               {"objects": 50, "success_rate": 0.98, "scene_success_rate": 0.9, "knocked_over": 0, "left_table": 0,
                "collisions": 2, "goals_repaired": 1, "goals": 10, "median_yaw_error_deg": 0.5,
                "max_yaw_error_deg": 12.25, "failures": {"off_yaw": 1}, "success_tolerance_m": 0.02,
                "success_yaw_tolerance_deg": 10.0})
    return folders


GOOD = {"ours": 0.004, "ours_unguided": 0.006, "ours_no_llm": 0.05, "ours_no_vlm": 0.06, "lookup": 0.02, "dallebot": 0.03}


def test_report_checks_claims_writes_headlines_and_syncs_the_readme(tmp_path, dinner, params):
    reports = tmp_path / "reports"
    folders = write_domain_metrics(reports, dinner, {d: GOOD for d in DOMAINS})
    readme = tmp_path / "README.md"
    readme.write_text("# Project\n\nprose\n\n<!-- report:coverage_pipeline -->\nstale\n<!-- /report:coverage_pipeline -->\n"
                      "more prose\n<!-- report:claims -->\n<!-- /report:claims -->\n")
    claims = write_report(folders, reports, params, readme=readme)
    by = {(c.key, c.test_set): c for c in claims}
    assert by[("beats_baselines", "pipeline")].holds is True
    assert by[("beats_lookup", "benchmark")].holds is True
    assert by[("ablations_below_dallebot", "pipeline")].holds is True
    # the fake methods' noise is the same in every domain: no left-handed gap
    assert by[("left_gap", "pipeline")].holds is False
    text = readme.read_text()
    assert "stale" not in text and "prose" in text and "more prose" in text
    blocks = readme_blocks(*results_and_claims(folders, params))
    assert blocks["coverage_pipeline"].strip() in text and blocks["claims"].strip() in text
    assert sync_readme(readme, blocks) == text  # idempotent
    assert ("| office_vanilla | 50 | 98.0% | 0.50° / 12.2° | 90% | 0 | 0 | 2 | 1 of 10 | off_yaw 1 |"
            in blocks["execution"])  # sim/metrics.py's keys
    assert "| within 2 cm and 10° |" in blocks["execution"]  # the tolerances execution.json was measured with
    report = (reports / "README.md").read_text()
    assert blocks["coverage_benchmark"].split("\n\n", 1)[1].strip() in report
    assert "dinner_vanilla/execution.json" in report and "office_vanilla/execution.json" not in report.split("##")[0]
    assert "Ours' mean coverage is below DALL-E-Bot-style's in every domain and test set scored above." in report
    orientation = report.split("## Orientation (goals as poses)", 1)[1].split("\n## ", 1)[0]
    ours_row = next(line for line in orientation.splitlines() if line.startswith("| Ours |"))
    assert re.search(r"\| \d\.\d{4} / \d+\.\d° / \d+% \|", ours_row), ours_row  # SE(2) / median yaw / within 10°
    for fig in ("coverage.png", "scaling.png", "error_rates.png"):
        assert (reports / fig).read_bytes()[:4] == b"\x89PNG"
    head = json.loads((reports / "headline.json").read_text())
    assert head["exec"] == 0.98 and head["recall"] is None
    ours = json.loads((folders["office_vanilla"] / "metrics.json").read_text())["test_sets"]["pipeline"]["methods"]["ours"]
    assert head["cs"]["ov"] == round(ours["coverage"]["mean"], 5) and set(head["func"]) == {"dv", "dl", "ov", "ol"}
    with pytest.raises(ReportError, match="block 'nonsense'"):
        readme.write_text("<!-- report:nonsense -->\n<!-- /report:nonsense -->\n")
        sync_readme(readme, blocks)


def test_the_report_says_where_ours_loses(tmp_path, dinner, params):
    scale = {d: GOOD for d in DOMAINS}
    scale["office_vanilla"] = {**GOOD, "ours": 0.05, "lookup": 0.004}  # Lookup beats ours there
    folders = write_domain_metrics(tmp_path, dinner, scale)
    claims = write_report(folders, tmp_path, params)
    lookup = next(c for c in claims if c.key == "beats_lookup" and c.test_set == "pipeline")
    assert lookup.holds is False and "office_vanilla: no" in lookup.evidence
    text = (tmp_path / "README.md").read_text()  # the report itself (no project README given)
    assert "**does not hold**" in text and "dinner_lefthanded/execution.json" in text
    # ours is behind DALL-E-Bot-style in office_vanilla only: its figures are drawn in, the rest linked
    behind = text.split("### Where ours is not closer than DALL-E-Bot-style", 1)[1].split("\n## ", 1)[0]
    assert "(domains/office_vanilla/figures/pipeline_behind_dallebot.png)" in behind
    assert "![ours behind DALL-E-Bot-style: office_vanilla, benchmark]" in behind
    assert "**office_vanilla, the pipeline's test split**: ours 0.0" in behind and "on seed 0's goals" in behind
    assert "![ours behind DALL-E-Bot-style: dinner_vanilla" not in behind
    assert "[dinner_vanilla, the hand-made benchmark](domains/dinner_vanilla/figures/benchmark_behind_dallebot.png)" in behind


def test_missing_domain_makes_claims_uncheckable_and_bad_files_are_named(tmp_path, dinner, params):
    folders = write_domain_metrics(tmp_path, dinner, {d: GOOD for d in DOMAINS})
    results = {r.name: r.metrics for r in load_results({"dinner_vanilla": folders["dinner_vanilla"]})}
    claims = check_claims(results, ["pipeline"])
    assert next(c for c in claims if c.key == "left_gap").holds is None
    bad = folders["dinner_vanilla"] / "metrics.json"
    data = json.loads(bad.read_text())
    del data["test_sets"]["pipeline"]["methods"]["ours"]["coverage"]
    write_json(bad, data)
    with pytest.raises(ReportError,
                       match=r"dinner_vanilla/metrics.json: test_sets.pipeline.methods.ours: missing field 'coverage'"):
        load_results({"dinner_vanilla": bad.parent})
    bad.write_text("{not json")
    with pytest.raises(ReportError, match="not valid JSON"):
        load_results({"dinner_vanilla": bad.parent})
    with pytest.raises(ReportError, match="no metrics.json"):
        write_report({"nowhere": tmp_path / "nowhere"}, tmp_path, params)


def test_figures_of_one_domain(tmp_path, dinner, seeds_run):
    scenes, runs = seeds_run
    t = aggregate_test_set(scenes, dinner, {s: r.scores for s, r in runs.items()}, {s: r.goals for s, r in runs.items()}, KL)
    metrics = {"test_sets": {"pipeline": t}}
    # What stage compare draws: each test set's figures, then the time per goal of the domain.
    written = write_test_set_figures("pipeline", t, scenes, runs[0].goals, dinner, KL, tmp_path, gallery_scenes=2)
    written.append(write_time_chart(metrics, dinner, tmp_path))
    names = {p.name for p in written}
    assert {"pipeline_kde_relative_positions.png", "pipeline_gallery.png", "pipeline_divergences.md",
            "pipeline_divergences.csv", "pipeline_coverage_per_scene.csv", "time_per_goal.png"} == names
    assert "| Ours |" in (tmp_path / "pipeline_divergences.md").read_text()
    assert (tmp_path / "pipeline_coverage_per_scene.csv").read_text().count("\n") == 1 + 3 * len(scenes)
    # eval.gallery_scenes 0 (the config allows it): no gallery, the rest as before
    none = write_test_set_figures("pipeline", t, scenes, runs[0].goals, dinner, KL, tmp_path / "none", gallery_scenes=0)
    assert {p.name for p in none} == names - {"pipeline_gallery.png", "time_per_goal.png"}


def test_the_scenes_where_ours_falls_furthest_behind_the_rival_and_their_figure(tmp_path, dinner):
    from PIL import Image

    from lvdiffusor.evaluation.metrics import as_poses
    from lvdiffusor.render import grid_size_px
    from lvdiffusor.reporting.figures import behind_figure, furthest_behind

    scenes = hand_scenes(4)
    truth = [s.positions() for s in scenes]
    off = np.array([0.05, 0.0])
    # ours: scene 2 far off (0.10 m per object), scene 0 a little (0.02 m), 1 and 3 on the truth;
    # the rival: 0.03 m off everywhere; each goal set holds a poor goal first, so "closest" matters
    far = {0: 0.02, 2: 0.10}
    ours = [as_poses(np.stack([t + 0.2, t + far.get(i, 0.0) * off / 0.05]), 0.0) for i, t in enumerate(truth)]
    rival = [as_poses(np.stack([t + 0.3, t + 0.03 * off / 0.05, t + 0.25]), 0.0) for t in truth]
    rows = furthest_behind(scenes, {"ours": ours, "dallebot": rival}, 3, "dallebot")
    assert [r[0] for r in rows] == [2, 0, 1]  # ours 0.036 behind; then 0.002 ahead; then 1 and 3 tie, by index
    i, a, b, c_ours, c_rival = rows[0]
    assert (a, b) == (1, 1)  # the closest goals, not the first
    assert c_ours == pytest.approx(4 * 0.10**2) and c_rival == pytest.approx(4 * 0.03**2)
    assert furthest_behind(scenes, {"ours": ours, "dallebot": rival}, 0, "dallebot") == []
    path = behind_figure(scenes, {"ours": ours, "dallebot": rival}, dinner, tmp_path / "behind.png", 2, "dallebot")
    with Image.open(path) as img:
        assert img.size == grid_size_px(6, dinner, 2)  # two scenes a column, three rows: test, ours, rival
    # stage compare draws it beside the gallery where ours and DALL-E-Bot-style are both there
    t = {"methods": {k: {"kl": {}} for k in ("ours", "dallebot")}, "per_scene": {}, "scene_ids": []}
    written = write_test_set_figures("pipeline", t, scenes, {"ours": ours, "dallebot": rival}, dinner, KL, tmp_path,
                                     gallery_scenes=2)
    assert tmp_path / "pipeline_behind_dallebot.png" in written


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


def plant(folder: Path, test_set: str, method: str, per_scene) -> None:
    """Rewrites `method`'s per-scene coverage in a domain's metrics.json, its mean and every paired test
    it is in, as stage compare would have written them."""
    path = folder / "metrics.json"
    metrics = json.loads(path.read_text())
    t = metrics["test_sets"][test_set]
    t["per_scene"][method]["coverage"] = [float(v) for v in per_scene]
    t["methods"][method]["coverage"]["mean"] = float(np.mean(per_scene))
    for a in t["methods"]:
        for b in t["methods"][a]["vs"]:
            if method in (a, b):
                t["methods"][a]["vs"][b]["coverage"] = paired_test(t["per_scene"][a]["coverage"],
                                                                   t["per_scene"][b]["coverage"])
    write_json(path, metrics)


def _ours(folder: Path, test_set: str = "pipeline") -> np.ndarray:
    return np.asarray(json.loads((folder / "metrics.json").read_text())["test_sets"][test_set]["per_scene"]["ours"]["coverage"])


def _cell(report: str, caption_start: str, row: str, column: int) -> str:
    table = report.split(caption_start, 1)[1].split("\n\n", 2)[1]
    line = next(l for l in table.splitlines() if l.startswith(f"| {row} |"))
    return line.split(" | ")[column]


def test_a_small_insignificant_gap_is_a_tie_and_a_significant_loss_is_marked(tmp_path, dinner, params):
    folders = write_domain_metrics(tmp_path, dinner, {d: GOOD for d in DOMAINS})
    ours = _ours(folders["dinner_vanilla"])
    # DALL-E-Bot-style a hair behind ours in 11 scenes and a hair ahead in 9: ours' mean is lower, but by
    # the paired test this is a tie
    tiny = np.where(np.arange(len(ours)) < 11, 1e-4, -1e-4)
    plant(folders["dinner_vanilla"], "pipeline", "dallebot", ours + tiny)
    # ... and clearly ahead of ours in every scene of office_vanilla: a significant loss of ours
    plant(folders["office_vanilla"], "pipeline", "dallebot", _ours(folders["office_vanilla"]) - 0.01)
    claims = write_report(folders, tmp_path, params)
    report = (tmp_path / "README.md").read_text()
    metrics = json.loads((folders["dinner_vanilla"] / "metrics.json").read_text())["test_sets"]["pipeline"]["methods"]
    assert metrics["ours"]["coverage"]["mean"] < metrics["dallebot"]["coverage"]["mean"]  # a mean rule would say "beats"
    caption = "On the pipeline's test split (m², mean ± 95% interval over seeds"
    tie, loss = _cell(report, caption, "DALL-E-Bot-style", 1), _cell(report, caption, "DALL-E-Bot-style", 3)
    assert "ours 11/20" in tie and "**" not in tie and "better" not in tie and "worse" not in tie
    assert "**ours 0/20" in loss and "ours worse**" in loss
    assert '"ours worse" where the method of the row is' in report  # the caption explains the mark
    rival = _cell(report, caption, "Rand-No-Coll", 1)
    assert "ours better**" in rival  # wins stay marked as before
    beats = next(c for c in claims if c.key == "beats_baselines" and c.test_set == "pipeline")
    assert beats.holds is False
    assert "dinner_vanilla: no (ours" in beats.evidence and "office_vanilla: no (ours" in beats.evidence
    assert "- *Ours has a lower coverage score than Rand-No-Coll and DALL-E-Bot in all four domains.* On the " \
           "pipeline's test split: **does not hold**." in report


def test_holm_adjusts_the_claims_tables_family_and_the_report_counts_its_tests(tmp_path, dinner, params):
    from lvdiffusor.reporting.claims import holm

    assert holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm([0.02, 0.9]) == pytest.approx([0.04, 0.9]) and holm([0.5, 0.9]) == [1.0, 1.0] and holm([]) == []
    folders = write_domain_metrics(tmp_path, dinner, {d: GOOD for d in DOMAINS})
    claims = write_report(folders, tmp_path, params)
    family = sum(c.tests for c in claims)
    assert family > 0 and all(c.family == family for c in claims)
    lookup = next(c for c in claims if c.key == "beats_lookup" and c.test_set == "pipeline")
    assert lookup.tests == 4 and "Holm" in lookup.evidence
    # the table's own count: beats_baselines 2, ablations 2 + 2, rand worst 6 (every other method), lookup 1,
    # guidance 1 per domain on each test set, and one left-handed gap per scenario
    assert family == 2 * (4 * (2 + 2 + 2 + 6 + 1 + 1) + 2)
    report = (tmp_path / "README.md").read_text()
    cells = 2 * 4 * 6  # ours against the 6 other methods, per domain and test set
    assert f"This report runs {family + 2 * cells} hypothesis tests. The {family} behind the table above" in report
    assert f"each p is Holm-adjusted over all {family}" in report
    # a win whose raw p passes (0.01) but whose Holm-adjusted p does not, in a family of over 100 tests,
    # is no win
    block = _test_set_block(dinner, tuple(sorted(GOOD.items())))
    t = {"p": 0.01, "wins": 15, "losses": 5, "ties": 0, "mean_difference": -0.01, "significant": True}
    assert outcome(t) == "win"
    block["methods"]["ours"]["vs"]["lookup"]["coverage"] = t
    checked = check_claims({d: {"test_sets": {"pipeline": block, "benchmark": block}} for d in DOMAINS},
                           ["pipeline", "benchmark"])
    lookup = next(c for c in checked if c.key == "beats_lookup")
    assert lookup.holds is False and "p = 0.01, Holm" in lookup.evidence


def test_the_left_handed_gap_is_tested_on_per_scene_gaps(tmp_path, dinner, params):
    folders = write_domain_metrics(tmp_path, dinner, {d: GOOD for d in DOMAINS})
    for d in ("dinner_lefthanded", "office_lefthanded"):  # DALL-E-Bot-style far behind where the hand is left
        plant(folders[d], "pipeline", "dallebot", _ours(folders[d]) + 0.05 + 0.001 * np.arange(20))
    claims = write_report(folders, tmp_path, params)
    gap = next(c for c in claims if c.key == "left_gap" and c.test_set == "pipeline")
    assert gap.holds is True and gap.tests == 2
    assert "Mann-Whitney U: left-handed larger in 100% of the pairs of scenes" in gap.evidence
    same = next(c for c in claims if c.key == "left_gap" and c.test_set == "benchmark")
    assert same.holds is False  # the same noise in every domain: no gap


def test_table_one_is_shown_on_both_test_sets_with_the_papers_methods_apart(tmp_path, dinner, params):
    folders = write_domain_metrics(tmp_path, dinner, {d: GOOD for d in DOMAINS})
    path = folders["dinner_lefthanded"] / "metrics.json"
    metrics = json.loads(path.read_text())
    for t in metrics["test_sets"].values():  # Lookup, a row the paper never had, planted lowest everywhere
        for setting in t["sensitivity"]["js"].values():
            setting["lookup"] = {pair: 0.0 for pair in setting["lookup"]}
    write_json(path, metrics)
    claims = write_report(folders, tmp_path, params)
    table_one = [c for c in claims if c.key == "table_one"]
    assert [c.holds for c in table_one] == [True, True] and table_one[0].tests == 0
    assert "the paper's methods only; an ordering of estimates, no test" in table_one[0].evidence
    report = (tmp_path / "README.md").read_text()
    section = report.split("## Marginal divergences on DinnerTable (Left-handed)", 1)[1].split("\n## ", 1)[0]
    for what in ("the pipeline's test split", "the hand-made benchmark"):
        part = section.split(f"### On {what}", 1)[1].split("###", 1)[0]
        paper, extra = part.split("Rows the paper never had", 1)
        assert "| Ours |" in paper and "| Rand-No-Coll |" in paper and "| Lookup |" not in paper
        assert "| Lookup |" in extra and "| Ours (unguided) |" in extra and "| Ours |" not in extra


def test_the_report_marks_a_study_whose_code_has_changed_since_and_no_fresh_one(tmp_path, dinner, params):
    from lvdiffusor.reporting.report import current_code

    folders = write_domain_metrics(tmp_path, dinner, {d: GOOD for d in DOMAINS})
    today = current_code()
    assert today and "compare" in today and "train" in today and "report" not in today
    old = {**today, "train": "0" * 64}  # measured before the training code changed
    row = {"multiplier": 1, "train_scenes": 165, "coverage": 0.04, "dallebot_coverage": 0.03, "goal_distance": 0.1,
           "functional_accuracy": 0.9, "collision_rate": 0.0, "train_seconds": 40.0}
    write_json(tmp_path / "studies" / "scaling.json",
               {"seed": 0, "commit": "a" * 40, "multipliers": [1], "domains": {"office_vanilla": [row]},
                "provenance": {"office_vanilla": {"commit": "a" * 40, "dirty": False, "code": old}}})
    point = {"value": 0.1, "coverage": {"benchmark": {"dinner_lefthanded": {"ours": 0.1, "dallebot": 0.2}}},
             "gaps": {"benchmark": {"left_gap": 0.1, "no_llm_gap": None, "no_vlm_gap": None, "vanilla_gap": None}}}
    write_json(tmp_path / "studies" / "error_rates.json",
               {"seed": 0, "commit": "b" * 40, "domains": ["dinner_lefthanded"], "rates": {"sloppy": [point]},
                "provenance": {"dinner_lefthanded": {"commit": "b" * 40, "dirty": False, "code": today}}})
    write_report(folders, tmp_path, params)
    report = (tmp_path / "README.md").read_text()
    scaling = report.split("## Data scaling", 1)[1].split("\n## ", 1)[0]
    drivers = report.split("## What drives the contrasts", 1)[1].split("\n## ", 1)[0]
    assert ("**Stale**: office_vanilla measured at commit aaaaaaaaaa; the code of stages train has changed since."
            in scaling)
    assert "Stale" not in drivers and "records no hash" not in drivers  # measured on today's code
    # a study file from before the record: it cannot say, and says so
    write_json(tmp_path / "studies" / "error_rates.json",
               {"seed": 0, "commit": "b" * 40, "domains": ["dinner_lefthanded"], "rates": {"sloppy": [point]}})
    write_report(folders, tmp_path, params)
    drivers = (tmp_path / "README.md").read_text().split("## What drives the contrasts", 1)[1].split("\n## ", 1)[0]
    assert "Provenance unknown: this study's file records no hash of the code it measured" in drivers
    assert "descriptive only" in drivers  # and it holds means only: no verdict


def test_the_relative_yaw_table_names_each_turning_pair_and_never_shows_a_negative_kl():
    """Only pairs of which neither object is round get a column; a KL of two equal densities
    (a rounding's -1e-17) reads 0.00; a method without an orientation block reads n/a."""
    from lvdiffusor.reporting.report import DomainResults, relative_yaw_table

    def method(kl):
        return {"orientation": {"kl": {"Keyboard2Mouse": {"mean": kl, "ci95": 0.01, "seeds": [kl]}}}}

    metrics = {"seeds": [0], "test_sets": {"pipeline": {"num_scenes": 3, "methods": {
        "ours": method(-1e-17), "dallebot": method(0.26), "lookup": {}}}}}
    table = relative_yaw_table([DomainResults("office_vanilla", "OfficeDesk (Vanilla)", metrics)], "pipeline")
    assert "OfficeDesk (Vanilla): Keyboard2Mouse" in table and "-0.00" not in table
    rows = {line.split(" | ")[0].strip("| "): line for line in table.splitlines()[2:]}
    assert "0.00 ± 0.01" in rows["Ours"] and "0.26 ± 0.01" in rows["DALL-E-Bot-style"] and "n/a" in rows["Lookup"]
    dinner = {"seeds": [0], "test_sets": {"pipeline": {"num_scenes": 3, "methods": {"ours": {"orientation": {"kl": {}}}}}}}
    assert relative_yaw_table([DomainResults("dinner_vanilla", "DinnerTable", dinner)], "pipeline") is None


def test_the_execution_paragraph_states_the_tolerances_params_give(params):
    """The report stage is given sim.success_tolerance and sim.success_yaw_tolerance_deg
    (dvc.yaml), and the paragraph says them; a value it was not given reads ?, never nan."""
    from lvdiffusor.config import to_dict
    from lvdiffusor.reporting.report import DomainResults, execution_intro

    results = [DomainResults("dinner_vanilla", execution={"execution_split": {"seed": 1, "test_scenes": 30,
                                                                                "scenes": ["a"] * 10}})]
    text = execution_intro(results, to_dict(params))
    assert "within 2 cm and 10° of its goal pose" in text
    bare = execution_intro(results, {"sim": {"arm": {"scale": 1.2}}})
    assert "within ? cm and ?° of its goal pose" in bare and "nan" not in bare


def test_the_joint_section_says_where_one_model_is_within_the_interval_and_how_the_composition_does(
        tmp_path, dinner, params):
    scale = {d: {**GOOD, "ours_joint": 0.004} for d in DOMAINS}
    scale["dinner_vanilla"] = {**GOOD, "ours_joint": 0.05}  # far behind the per-domain model there
    scale["office_lefthanded"] = {**GOOD, "ours_joint": 0.004, "ours_composed": 0.006, "mirrored": 0.004}
    folders = write_domain_metrics(tmp_path, dinner, scale)
    write_report(folders, tmp_path, params)
    report = (tmp_path / "README.md").read_text()
    section = report.split("## One model for many functions", 1)[1].split("\n## ", 1)[0]
    assert "On the pipeline's test split: within the interval in 3 of 4 domains." in section
    row = next(line for line in section.splitlines() if line.startswith("| dinner_vanilla |"))
    assert "| **no** |" in row and "**per-domain better**" in row
    kept = next(line for line in section.splitlines() if line.startswith("| office_vanilla |"))
    assert "| yes |" in kept
    held = section.split("### A function it never saw: office_lefthanded", 1)[1]
    verdict = next(line for line in held.splitlines() if line.startswith("On the pipeline's test split: "))
    assert "of its goals" in verdict and "the bar of 90%" in verdict
    assert "Rand-No-Coll (p " in verdict and "x the dedicated model's" in verdict
    for name in ("| Ours |", "| Ours, one model |", "| Ours, one model, function held out |",
                 "| Mirror domain's model, mirrored (hand-made) |", "| Rand-No-Coll |"):
        assert any(line.startswith(name) for line in held.splitlines()), name
    assert "and the section on one model for many functions" in report  # counted with the report's tests
