"""Fair baselines (issue 29, item 2): the common collision treatment every method's goals get (the
executor's goal repair), scored raw and treated, the placement table's two rows per method, and
Lookup's K distinct goals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lvdiffusor.evaluation import KLConfig, aggregate_test_set, run_methods
from lvdiffusor.evaluation.lookup import Lookup
from lvdiffusor.evaluation.methods import LookupMethod
from lvdiffusor.evaluation.model_free import MethodResult
from lvdiffusor.evaluation.metrics import as_poses
from lvdiffusor.evaluation.treatment import treat_goals, treated_scores
from lvdiffusor.functional import has_collision
from lvdiffusor.io import write_json
from lvdiffusor.reporting.report import layout_table, load_results, readme_blocks
from lvdiffusor.scene import Scene, SceneObject

KL = KLConfig(grid_size=32, bandwidth="scott", min_std=0.005, floor=1e-6)


def setting(i: int = 0, dx: float = 0.0) -> Scene:
    """A right-handed place setting (plate, fork left, knife and spoon right) shifted by dx."""
    return Scene(f"t{i}", [
        SceneObject("plate", 0.26, 0.26, dx, 0.0),
        SceneObject("fork", 0.03, 0.18, -0.2 + dx, 0.0),
        SceneObject("knife", 0.02, 0.21, 0.2 + dx, 0.0),
        SceneObject("spoon", 0.04, 0.16, 0.26 + dx, 0.0),
    ])


class FixedGoals:
    """A baseline that emits the given goals (per scene K x N x 3 poses), whatever it is asked."""

    def __init__(self, key: str, goals: list[np.ndarray]):
        self.key = key
        self.goals = goals

    def generate(self, scenes, num_samples, seed) -> MethodResult:
        return MethodResult([g.copy() for g in self.goals], 0.01)


def colliding_and_clean(scenes: list[Scene]) -> list[np.ndarray]:
    """Per scene: goal 0 the fork on the plate (a collision), goal 1 the scene's own (clean) layout."""
    out = []
    for s in scenes:
        bad = s.positions().copy()
        bad[1] = bad[0] + (0.05, 0.0)  # the fork laid over the plate
        out.append(as_poses(np.stack([bad, s.positions()]), 0.0))
    return out


def test_a_colliding_baseline_goal_collides_raw_and_not_after_the_treatment(dinner):
    scenes = [setting(i, 0.01 * i) for i in range(4)]
    goals = colliding_and_clean(scenes)
    assert all(has_collision(s.with_positions(g[0]), dinner) and not has_collision(s.with_positions(g[1]), dinner)
               for s, g in zip(scenes, goals))
    run = run_methods(scenes, [FixedGoals("dallebot", goals)], dinner, num_samples=2, seed=0)
    raw = run.scores["dallebot"]
    assert raw.rates["collision_rate"] == 0.5  # goal 0 of every scene

    treated_goals, counters = treat_goals(dinner, scenes, run.goals["dallebot"])
    assert counters["goals"] == 8 and counters["goals_repaired"] == 4 and counters["repair_failed"] == 0
    assert counters["mean_repair_m"] > 0
    for s, raw_g, g in zip(scenes, goals, treated_goals):
        assert not has_collision(s.with_positions(g[0]), dinner)
        np.testing.assert_array_equal(g[1], raw_g[1])  # a clean goal is left as it is
    treated = treated_scores(dinner, scenes, run.goals)["dallebot"]
    assert treated.rates["collision_rate"] == 0.0
    assert treated.extras["goals_repaired"] == 4

    # metrics.json keeps the raw keys as they were and adds the treated block beside them
    t = aggregate_test_set(scenes, dinner, {0: run.scores}, {0: run.goals}, KL, {0: {"dallebot": treated}})
    m = t["methods"]["dallebot"]
    assert m["collision_rate"]["mean"] == 0.5 and m["treated"]["collision_rate"]["mean"] == 0.0
    assert m["coverage"]["mean"] == pytest.approx(np.mean(raw.coverage))
    assert m["treated"]["coverage"]["mean"] == pytest.approx(np.mean(treated.coverage))
    assert m["treated"]["goals_repaired"] == 4 and m["treated"]["goals"] == 8
    assert set(t["scored_goals"]) == {"raw", "treated"}


def test_the_treatment_leaves_collision_free_goals_alone(dinner):
    scenes = [setting(i, 0.01 * i) for i in range(3)]
    goals = [as_poses(np.stack([s.positions()] * 2), 0.0) for s in scenes]
    treated, counters = treat_goals(dinner, scenes, goals)
    assert counters["goals_repaired"] == 0 and counters["mean_repair_m"] == 0.0
    for a, b in zip(goals, treated):
        np.testing.assert_array_equal(a, b)


def test_aggregate_wants_treated_scores_for_every_seed_of_a_method(dinner):
    scenes = [setting(i) for i in range(3)]
    run = run_methods(scenes, [FixedGoals("lookup", colliding_and_clean(scenes))], dinner, 2, 0)
    with pytest.raises(ValueError, match="no treated scores for seeds \\[0\\]"):
        aggregate_test_set(scenes, dinner, {0: run.scores}, {0: run.goals}, KL, {0: {}})


# ---------------------------------------------------------------------------------- Lookup


def train_layouts(n: int, copies: int = 0) -> list[Scene]:
    """`copies` exact copies of the first layout, then n distinct training place settings (each
    shifted along x): every one fits the test objects' sizes exactly, so they rank in this order."""
    distinct = [Scene(f"tr{i}", setting(i, 0.004 * i).objects) for i in range(n)]
    return [Scene(f"copy{j}", distinct[0].objects) for j in range(copies)] + distinct


def assert_distinct(goals: np.ndarray) -> None:
    keys = {np.round(g, 4).tobytes() for g in goals}
    assert len(keys) == len(goals), "Lookup gave the same goal twice"


def test_lookup_gives_k_distinct_goals_when_enough_distinct_layouts_exist(dinner):
    """Five copies of the best-fitting layout rank first; Lookup takes one of them and then the next
    distinct layouts, not five copies and the original."""
    lookup = Lookup(dinner, train_layouts(6, copies=5))
    drawn = lookup.draw(setting(), 6, np.random.default_rng(0))
    assert drawn.goals.shape == (6, 4, 3) and drawn.distinct == 6 and drawn.other_objects == 0
    assert_distinct(drawn.goals)
    np.testing.assert_allclose(drawn.goals[0], as_poses(setting().positions(), 0.0))  # the nearest first, its yaws


def test_lookup_fills_in_from_the_nearest_other_objects_then_repeats_and_says_so(dinner):
    same = train_layouts(2)
    other = [Scene("with_cup", [*setting(9, 0.03).objects, SceneObject("cup", 0.08, 0.08, 0.3, 0.2)])]
    lookup = Lookup(dinner, same + other)
    drawn = lookup.draw(setting(), 3, np.random.default_rng(0))
    assert drawn.distinct == 3 and drawn.other_objects == 1
    assert_distinct(drawn.goals)
    np.testing.assert_allclose(drawn.goals[2][:, :2], setting(9, 0.03).positions())  # the other multiset's goal last


def test_lookup_copies_its_layouts_yaw_and_fills_in_upright(dinner):
    turned = [Scene(f"l{i}", [o.turned(0.2 if o.category == "knife" else 0.0) for o in setting(i, 0.01 * i).objects])
              for i in range(2)]
    with_cup = Scene("q", [*setting().objects, SceneObject("cup", 0.11, 0.08)])
    drawn = Lookup(dinner, turned).draw(with_cup, 2, np.random.default_rng(0))
    knife, cup = with_cup.categories.index("knife"), with_cup.categories.index("cup")
    assert np.all(drawn.goals[:, knife, 2] == 0.2) and np.all(drawn.goals[:, cup, 2] == 0.0)

    few = LookupMethod(Lookup(dinner, train_layouts(2, copies=3)))
    result = few.generate([setting(0), setting(1)], 4, seed=0)
    assert result.extras["scenes_fewer_distinct"] == 2 and result.extras["distinct_goals_mean"] == 2
    for g in result.goals:  # the two distinct goals, in order, twice
        np.testing.assert_array_equal(g[0], g[2])
        np.testing.assert_array_equal(g[1], g[3])
        assert not np.array_equal(g[0], g[1])


# ----------------------------------------------------------------------- the placement table


def test_the_placement_table_shows_every_method_raw_and_treated(tmp_path, dinner):
    scenes = [setting(i, 0.01 * i) for i in range(4)]
    goals = colliding_and_clean(scenes)
    methods = [FixedGoals(k, goals) for k in ("ours", "lookup", "dallebot")]
    folders = {}
    for d in ("dinner_vanilla", "office_vanilla"):
        runs = {s: run_methods(scenes, methods, dinner, 2, s) for s in (0, 1)}
        treated = {s: treated_scores(dinner, scenes, r.goals) for s, r in runs.items()}
        t = aggregate_test_set(scenes, dinner, {s: r.scores for s, r in runs.items()},
                               {s: r.goals for s, r in runs.items()}, KL, treated)
        folders[d] = tmp_path / d
        write_json(folders[d] / "metrics.json", {"domain": d, "seeds": [0, 1], "num_samples": 2,
                                                 "test_sets": {"pipeline": t}})
    assert "treated" in json.loads((folders["dinner_vanilla"] / "metrics.json").read_text())["test_sets"][
        "pipeline"]["methods"]["ours"]
    results = load_results(folders)
    table = layout_table(results, "pipeline")
    rows = {line.split(" | ")[0].lstrip("| "): line for line in table.splitlines()[2:]}
    for label in ("Ours", "Lookup", "DALL-E-Bot-style"):
        raw, treated = rows[f"{label} (raw)"], rows[f"{label} (treated)"]
        assert raw.count("/ 0.50 /") == 2  # the collision rate of the raw goals, in both domains
        assert treated.count("50% repaired") == 2 and "/ 0.00 /" in treated
    assert "(test layouts)" in rows
    assert "raw" in readme_blocks(results, [])["coverage_pipeline"].split("\n\n")[0]
