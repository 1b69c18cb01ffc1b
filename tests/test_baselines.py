"""The baselines and the method interface, on hand-made scenes, detections and fake backends."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from omegaconf import OmegaConf
from PIL import Image

from lvdiffusor.evaluation.baselines import (
    BaselineError,
    DalleBot,
    RandNoColl,
    attempt_seed,
    filter_detections,
    match_detections,
)
from lvdiffusor.evaluation.methods import DiffusionMethod
from lvdiffusor.evaluation.model_free import DalleBotMethod, RandNoCollMethod, configuration, dallebot_prompt
from lvdiffusor.geometry import fold_yaw
from lvdiffusor.scene import Scene, SceneObject, pairwise_overlap


def obj(category, w, h, x=math.nan, y=math.nan):
    return SceneObject(category, w, h, x, y)


def full_desk() -> Scene:
    """The largest office scene the domain allows: 9 objects, the big ones included."""
    return Scene("desk", [
        obj("monitor", 0.6, 0.24), obj("keyboard", 0.45, 0.16), obj("mouse", 0.07, 0.12),
        obj("laptop", 0.35, 0.24), obj("notebook", 0.21, 0.28), obj("book", 0.19, 0.26),
        obj("book", 0.17, 0.24), obj("lamp", 0.19, 0.19), obj("mug", 0.12, 0.095),
    ])


def place_setting() -> Scene:
    return Scene("dinner", [
        obj("plate", 0.26, 0.26, 0.0, 0.0), obj("fork", 0.03, 0.18, -0.2, 0.0),
        obj("knife", 0.02, 0.21, 0.2, 0.0), obj("saucer", 0.14, 0.14, 0.3, 0.2),
        obj("cup", 0.11, 0.08, 0.3, 0.2),
    ])


# ---------------------------------------------------------------- Rand-No-Coll


@pytest.mark.parametrize("seed", range(5))
def test_rand_no_coll_never_overlaps_and_stays_inside(office, dinner, seed):
    for domain, scene in ((office, full_desk()), (dinner, place_setting())):
        placer = RandNoColl(domain)
        goals = placer.goals(scene, 4, np.random.default_rng(seed))
        assert goals.shape == (4, len(scene), 3)
        for poses in goals:
            layout = scene.with_poses(poses)
            assert all(domain.ws.contains(o, tol=1e-9) for o in layout.objects)
            assert pairwise_overlap(poses[:, :2], scene.sizes(), poses[:, 2]).max() < 1e-12
            for o, yaw in zip(scene.objects, poses[:, 2]):  # uniform yaws, folded by the symmetry
                assert yaw == fold_yaw(yaw, domain.symmetry(o.category))
                assert yaw == 0.0 or domain.symmetry(o.category) != "full"


def test_rand_no_coll_yaws_are_uniform_over_each_symmetry(dinner):
    rng = np.random.default_rng(0)
    placer = RandNoColl(dinner)
    poses = np.concatenate([placer.layout(place_setting(), rng)[None] for _ in range(300)])
    cats = place_setting().categories
    cup, knife = poses[:, cats.index("cup"), 2], poses[:, cats.index("knife"), 2]
    # a quarter of each range's draws in each quarter of it
    assert np.histogram(cup, bins=4, range=(-math.pi, math.pi))[0].min() > 50
    assert np.histogram(knife, bins=4, range=(-math.pi / 2, math.pi / 2))[0].min() > 50


def test_rand_no_coll_is_seeded(dinner):
    placer = RandNoColl(dinner)
    a = placer.layout(place_setting(), np.random.default_rng(7))
    b = placer.layout(place_setting(), np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)


def test_rand_no_coll_reports_an_unplaceable_scene(dinner):
    # Seven 0.28 m plates cannot lie side by side on a 0.9 x 0.6 m table (at most 3 x 2).
    plates = Scene("plates", [obj("plate", 0.28, 0.28) for _ in range(7)])
    with pytest.raises(BaselineError, match="scene plates"):
        RandNoColl(dinner, max_tries=20, max_restarts=3).layout(plates, np.random.default_rng(0))
    huge = Scene("huge", [obj("plate", 1.0, 0.2)])
    with pytest.raises(BaselineError, match="larger than the workspace"):
        RandNoColl(dinner).layout(huge, np.random.default_rng(0))


# ---------------------------------------------------------------- DALL-E-Bot filter and matching


def test_filter_accepts_a_clean_detection_with_stacking_and_extras(dinner):
    scene = place_setting()
    detections = list(scene.objects) + [obj("napkin", 0.14, 0.17, -0.35, 0.0)]  # not asked for
    assert filter_detections(scene, detections, dinner) is None


def test_filter_rejects_missing_duplicate_and_overlap(dinner):
    scene = place_setting()
    objs = scene.objects
    assert filter_detections(scene, objs[:2] + objs[3:], dinner) == "missing knife"
    assert filter_detections(scene, objs + [obj("fork", 0.03, 0.18, -0.3, 0.0)], dinner) == "duplicate fork"
    knife_on_plate = objs[:2] + [obj("knife", 0.02, 0.21, 0.1, 0.0)] + objs[3:]
    assert filter_detections(scene, knife_on_plate, dinner) == "overlap plate/knife"
    flat = objs + [obj("napkin", 0.0, 0.17, -0.35, 0.0)]
    assert filter_detections(scene, flat, dinner) == "malformed napkin box"


def test_hungarian_matches_same_category_by_size():
    scene = Scene("books", [obj("book", 0.15, 0.22), obj("mouse", 0.06, 0.1), obj("book", 0.19, 0.26)])
    detections = [
        obj("book", 0.185, 0.255, 0.4, 0.1),  # the big book
        obj("mouse", 0.065, 0.11, 0.2, -0.1),
        obj("book", 0.152, 0.221, -0.4, 0.1),  # the small book
        obj("lamp", 0.17, 0.17, 0.0, 0.3),  # nobody asked for it
    ]
    poses = match_detections(scene, detections)
    np.testing.assert_array_equal(poses, [[-0.4, 0.1, 0.0], [0.2, -0.1, 0.0], [0.4, 0.1, 0.0]])
    # the detector's yaw is the goal's; a box read with its sides the other way round is turned a quarter
    turned = [detections[0].turned(0.3), obj("mouse", 0.11, 0.065, 0.2, -0.1), detections[2]]
    poses = match_detections(scene, turned)
    assert poses[:, 2].tolist() == pytest.approx([0.0, math.pi / 2, 0.3])
    with pytest.raises(BaselineError, match="scene books"):
        match_detections(scene, detections[:2])


@dataclass
class _Generated:
    image: Image.Image
    truth: list | None = None


class FakeVLM:
    """Records the seeds it is asked for; its images are blank."""

    def __init__(self):
        self.seeds: list[int] = []
        self.prompts: list[str] = []

    def generate(self, prompts, seeds):
        self.prompts += prompts
        self.seeds += seeds
        return [_Generated(Image.new("RGB", (8, 8))) for _ in prompts]


class ScriptedDetector:
    """Returns the scripted detections in turn, then the last one forever."""

    def __init__(self, *script):
        self.script = list(script)
        self.calls = 0

    def detect(self, image):
        self.calls += 1
        return self.script[min(self.calls, len(self.script)) - 1]


def test_dallebot_failure_path_counts_ten_attempts_and_scores_a_random_layout(dinner):
    scene = configuration(place_setting())
    missing_fork = [o for o in place_setting().objects if o.category != "fork"]
    vlm, detector = FakeVLM(), ScriptedDetector(missing_fork)
    placer = RandNoColl(dinner)
    bot = DalleBot(vlm, detector, dinner, lambda s: "a prompt", placer, max_attempts=10)
    xy, record = bot.goal(scene, seed=123)
    assert record.attempts == 10 and not record.success
    assert record.reasons == ["missing fork"] * 10
    assert detector.calls == 10 and vlm.seeds == [attempt_seed(123, a) for a in range(10)]
    assert len(set(vlm.seeds)) == 10
    np.testing.assert_array_equal(xy, placer.layout(scene, np.random.default_rng([123, 10])))

    result = DalleBotMethod(bot).generate([place_setting()], 2, seed=0)
    assert result.extras["failures"] == 2 and result.extras["failure_rate"] == 1.0
    assert result.extras["attempts_mean"] == 10.0 and result.extras["rejected_missing"] == 20.0
    assert result.goals[0].shape == (2, 5, 3)  # poses: the random layout's, at its own yaws


def test_dallebot_takes_the_first_image_that_passes(dinner):
    truth = place_setting()
    good = [o.moved(o.x + 0.01, o.y) for o in truth.objects]
    duplicate = good + [obj("knife", 0.02, 0.21, 0.4, -0.2)]
    detector = ScriptedDetector(duplicate, duplicate, good)
    bot = DalleBot(FakeVLM(), detector, dinner, lambda s: "p", RandNoColl(dinner), max_attempts=10)
    xy, record = bot.goal(configuration(truth), seed=1)
    assert record.success and record.attempts == 3 and record.reasons == ["duplicate knife"] * 2
    np.testing.assert_allclose(xy[:, :2], truth.positions() + (0.01, 0.0), atol=1e-12)
    assert not xy[:, 2].any()  # the detections' yaw, upright


def test_dallebot_prompt_asks_for_the_test_objects(dinner):
    prompt = dallebot_prompt(dinner)(place_setting())
    assert "one plate, one fork, one knife, one saucer, one cup" in prompt
    assert prompt == dallebot_prompt(dinner)(place_setting())


# ---------------------------------------------------------------- the method interface


def test_methods_see_the_configuration_not_the_ground_truth(dinner):
    seen = []

    def fake_draw_goals(model, scenes, num_samples, solver, solver_cfg, seed):
        from types import SimpleNamespace

        seen.extend(scenes)
        return SimpleNamespace(positions=[np.zeros((num_samples, len(s), 2)) for s in scenes],
                               yaws=[np.full((num_samples, len(s)), 0.5) for s in scenes], nfe=1)

    method = DiffusionMethod("ours", object(), "heun", {"steps": 3}, fake_draw_goals)
    turned = Scene("turned", [o.turned(0.3) for o in place_setting().objects])
    result = method.generate([turned], 3, seed=0)
    assert result.goals[0].shape == (3, 5, 3) and result.num_goals == 3
    assert np.all(result.goals[0][..., 2] == 0.5)  # the model's yaw
    assert not any(o.has_pose for o in seen[0].objects)
    assert all(o.yaw == 0.0 for o in seen[0].objects)  # nor the test layout's yaw
    assert [o.category for o in seen[0].objects] == place_setting().categories


def test_rand_no_coll_method_is_deterministic_per_scene(dinner):
    method = RandNoCollMethod(RandNoColl(dinner))
    scenes = [place_setting(), Scene("other", place_setting().objects[:3])]
    a = method.generate(scenes, 2, seed=5).goals
    b = method.generate(scenes[:1], 2, seed=5).goals
    np.testing.assert_array_equal(a[0], b[0])
    assert not np.array_equal(a[0], method.generate(scenes[:1], 2, seed=6).goals[0])


def test_baselines_are_configured_by_params(params, dinner):
    from lvdiffusor.config import to_dict

    ev = to_dict(params.eval)
    placer = RandNoColl(dinner, **ev["rand_no_coll"])
    assert placer.layout(place_setting(), np.random.default_rng(0)).shape == (5, 3)
    assert ev["dallebot"]["max_attempts"] == 10


# ---------------------------------------------------------------- stored baselines (stage baselines -> evaluate)


def test_stored_baselines_give_back_the_goals_seconds_and_counters_that_were_drawn(tmp_path, dinner):
    from lvdiffusor.evaluation.metrics import MetricError
    from lvdiffusor.jobs.stored import read_stored, runs_path, write_seed

    method = RandNoCollMethod(RandNoColl(dinner))
    sets = {"pipeline": [place_setting(), Scene("other", place_setting().objects[:3])], "benchmark": [place_setting()]}
    drawn = {name: {"rand_no_coll": method.generate(scenes, 3, seed=4)} for name, scenes in sets.items()}
    drawn["pipeline"]["rand_no_coll"].extras["attempts_mean"] = 1.25
    write_seed(tmp_path, 4, sets, drawn, 3)
    for name, scenes in sets.items():
        stored = read_stored(tmp_path, 4, name, scenes)["rand_no_coll"]
        back, original = stored.generate(scenes, 3, seed=4), drawn[name]["rand_no_coll"]
        assert back.seconds == original.seconds and back.extras == original.extras
        for a, b in zip(back.goals, original.goals):
            np.testing.assert_array_equal(a, b)  # float64 centres: scored exactly as drawn
    stored = read_stored(tmp_path, 4, "pipeline", sets["pipeline"])["rand_no_coll"]
    with pytest.raises(MetricError, match="another K"):
        stored.generate(sets["pipeline"], 2, seed=4)
    with pytest.raises(MetricError, match="other test scenes"):
        stored.generate(sets["pipeline"][:1], 3, seed=4)
    with pytest.raises(MetricError, match="drawn for other scenes; rerun stage baselines"):
        read_stored(tmp_path, 4, "pipeline", sets["benchmark"])
    with pytest.raises(MetricError, match=r"seed1\.json: no baseline goals for seed 1"):
        read_stored(tmp_path, 1, "pipeline", sets["pipeline"])
    assert runs_path(tmp_path, 4).parent.name == "baselines"


def test_the_comparison_takes_the_stored_baselines_in_the_methods_order(tmp_path, dinner, params, monkeypatch):
    from lvdiffusor.evaluation import lineup as comparison
    from lvdiffusor.evaluation.metrics import MetricError
    from lvdiffusor.names import LABELS, MODEL_FREE

    monkeypatch.setattr("lvdiffusor.diffusion.load_model", lambda path: path)
    stored = {k: RandNoCollMethod(RandNoColl(dinner)) for k in MODEL_FREE}
    methods = comparison.make_methods(params, dinner, lambda v: f"model-{v}", [place_setting()], baselines=stored)
    joint_keys = ("ours_joint", "ours_composed", "mirrored")  # rows only where joint models are given
    assert [m.key for m in methods[:-2]] + list(MODEL_FREE) == [k for k in LABELS if k not in joint_keys]
    assert methods[-2:] == [stored[k] for k in MODEL_FREE]
    assert methods[0].model == "model-full"
    loaded = []
    monkeypatch.setattr("lvdiffusor.diffusion.load_model", lambda path: loaded.append(path) or path)
    only_full = comparison.make_methods(params, dinner, lambda v: f"model-{v}", [place_setting()], baselines=stored,
                                        variants=["full"])
    assert [m.key for m in only_full[:-2]] == ["ours", "ours_unguided", "ours_t1", "lookup"]
    assert loaded == ["model-full"]  # an ablation's model is not even read
    by_key = {m.key: m.solver_cfg for m in only_full[:3]}
    assert by_key["ours"]["temperature"] == params.sampler.temperature != 1.0
    assert "guidance" not in by_key["ours_unguided"] and by_key["ours_unguided"]["temperature"] == params.sampler.temperature
    assert by_key["ours_t1"] == {**by_key["ours"], "temperature": 1.0, "prior": "iid"} != by_key["ours"]
    # at temperature 1 with iid draws the row would copy ours': it is not made
    warm = OmegaConf.merge(params, {"sampler": {"temperature": 1.0, "prior": "iid"}})
    keys = [m.key for m in comparison.make_methods(warm, dinner, lambda v: v, [place_setting()], baselines=stored)]
    assert "ours_t1" not in keys and "ours_unguided" in keys
    # with repulsion on, ours keeps it and ours_t1, K independent draws, does not
    pushed = OmegaConf.merge(params, {"sampler": {"repulsion": {"weight": 3.0}}})
    by_key = {m.key: m.solver_cfg for m in comparison.make_methods(pushed, dinner, lambda v: v, [place_setting()],
                                                                   baselines=stored)[:3]}
    assert by_key["ours"]["repulsion"]["weight"] == 3.0 == by_key["ours_unguided"]["repulsion"]["weight"]
    assert by_key["ours_t1"]["repulsion"] == {**by_key["ours"]["repulsion"], "weight": 0.0}
    with pytest.raises(MetricError, match="lack"):
        comparison.make_methods(params, dinner, lambda v: v, [place_setting()], baselines={"dallebot": stored["dallebot"]})
