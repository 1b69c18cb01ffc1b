"""The embedded rules reasoner: phase 1 text, phase 2 selection, and placement by optimisation.

Refined layouts must keep the rules in every domain, stay inside the workspace without
overlaps, and stay where the detections were when those were already fine; text-only layouts
of the same objects with the same sizes must be identical (the w/o-VLM ablation's poverty).
"""

from __future__ import annotations

import numpy as np
import pytest

from lvdiffusor.functional import has_collision, is_functional, out_of_workspace
from lvdiffusor.llm import Refiner, RulesBackend, RulesReasoner
from lvdiffusor.llm.batch import text_only_objects
from lvdiffusor.llm.protocol import build_messages, read_request
from lvdiffusor.llm.rules import requirements_text, select_items
from lvdiffusor.placement import canonical_layout, place
from lvdiffusor.scene import Scene
from lvdiffusor.scene import SceneObject as O


def keeps_everything(scene, domain) -> bool:
    return is_functional(scene, domain) and not has_collision(scene, domain) and not out_of_workspace(scene, domain)


def sample_objects(domain, rng):
    """Returns a plausible object list of the domain with sizes drawn inside the ranges."""
    counts = dict(domain.required)
    for c, spec in domain.optional.items():
        if rng.random() < spec.p:
            counts[c] = int(rng.integers(1, spec.max_count + 1))
    for c, partner in domain.companions.items():
        if c in counts:
            counts[partner] = counts[c]
    while sum(counts.values()) > domain.max_objects:
        c = next(c for c in reversed(list(counts)) if c not in domain.required)
        counts.pop(c)
        if c in domain.companions.values():
            counts.pop(next(k for k, v in domain.companions.items() if v == c), None)
    return text_only_objects(counts, domain, int(rng.integers(1 << 30)))


def mirror_handedness(domain, scene: Scene) -> Scene:
    """Returns the scene mirrored in x: a functional layout for the other hand."""
    return Scene(scene.id, [o.moved(-o.x, o.y) for o in scene.objects])


def functional_scene(domain, objects, scene_id) -> Scene:
    cats = [o.category for o in objects]
    sizes = np.array([[o.width, o.height] for o in objects])
    xy, _ = place(domain, cats, sizes, None)
    return Scene(scene_id, [o.moved(*p) for o, p in zip(objects, xy)])


def refiner(domain) -> Refiner:
    return Refiner(RulesBackend([domain], temperature=0.0, seed=0), domain)


def test_phase_one_text_follows_the_users_hand(dinner, dinner_left, office):
    left = requirements_text(dinner_left)
    assert "left-handed" in left
    assert "The fork lies to the right of the plate (the non-dominant hand)." in left
    assert "The knife lies to the left of the plate (the dominant hand)." in left
    assert "The fork lies to the left of the plate" in requirements_text(dinner)
    assert "The mouse lies to the right of the keyboard (the dominant hand)." in requirements_text(office)
    # Limited to the kept objects, it names no relation of an absent one.
    assert "glass" not in requirements_text(dinner, ["plate", "fork", "knife"]).split("It needs")[1].split(".", 1)[1]


def items(*rows):
    return [dict(zip(("category", "width", "height", "x", "y", "confidence"), r)) for r in rows]


def test_selection_keeps_the_most_confident_then_the_most_central(dinner):
    its = items(
        ("plate", 0.26, 0.26, 0.0, 0.0, 0.9),
        ("fork", 0.03, 0.18, -0.3, 0.0, 0.8),   # same confidence as 2, less central
        ("fork", 0.03, 0.18, -0.2, 0.0, 0.8),
        ("fork", 0.03, 0.18, -0.1, 0.2, 0.95),  # the most confident
        ("knife", 0.02, 0.21, 0.2, 0.0, 0.9),
        ("teapot", 0.2, 0.2, 0.3, 0.2, 0.99),   # not part of the vocabulary
        ("saucer", 0.14, 0.14, 0.3, -0.2, 0.9),  # a companion without its cup
    )
    kept, removed, rejection = select_items(dinner, its)
    assert rejection is None
    assert kept == [0, 3, 4]
    reasons = {r.id: r.reason for r in removed}
    assert set(reasons) == {1, 2, 5, 6}
    assert reasons[5] == "a teapot is not part of a dinner table place setting"
    assert reasons[6] == "a saucer without a cup is not needed"
    assert reasons[1].startswith("redundant fork")
    # Of the two equally confident forks, the more central survives when one more is allowed.
    its2 = [its[0], its[1], its[2], its[4]]
    assert select_items(dinner, its2)[0] == [0, 2, 3]


def test_a_missing_required_object_rejects_the_scene(dinner_left):
    scene = Scene("s", [O("plate", 0.26, 0.26, 0, 0, 0.9), O("knife", 0.02, 0.21, -0.2, 0, 0.9)])
    outcome = refiner(dinner_left).refine(scene)
    assert not outcome.accepted and outcome.reason == "missing required object: fork"


def test_the_object_limit_drops_optional_objects_first(dinner):
    objs = [("plate", 0.26, 0.26, 0, 0, 0.5), ("fork", 0.03, 0.18, -0.2, 0, 0.5), ("knife", 0.02, 0.21, 0.2, 0, 0.5),
            ("spoon", 0.04, 0.16, 0.25, 0, 0.99), ("glass", 0.08, 0.08, 0.2, 0.2, 0.99), ("napkin", 0.14, 0.17, -0.3, 0, 0.99),
            ("bowl", 0.16, 0.16, 0, 0.2, 0.99), ("cup", 0.11, 0.085, 0.3, -0.2, 0.99), ("saucer", 0.14, 0.14, 0.3, -0.2, 0.99)]
    kept, removed, _ = select_items(dinner, items(*objs))
    assert len(kept) == dinner.max_objects == 8
    assert {0, 1, 2} <= set(kept)
    assert [r.reason for r in removed] == ["over the limit of 8 objects"]


@pytest.mark.parametrize("name", ["dinner_vanilla", "dinner_lefthanded", "office_vanilla", "office_lefthanded"])
def test_wrong_handed_scenes_are_refined_into_functional_ones(name, domains):
    domain = domains[name]
    rng = np.random.default_rng(7)
    r = refiner(domain)
    for k in range(12):
        good = functional_scene(domain, sample_objects(domain, rng), f"s{k}")
        wrong = mirror_handedness(domain, good)
        has_handed_rule = any(rule.kind == "side" for rule in domain.rules)
        assert has_handed_rule and not is_functional(wrong, domain)
        outcome = r.refine(wrong)
        assert outcome.accepted, outcome.reason
        assert keeps_everything(outcome.scene, domain)
        assert [o.category for o in outcome.scene.objects] == [o.category for o in wrong.objects]
        assert [(o.width, o.height) for o in outcome.scene.objects] == [(o.width, o.height) for o in wrong.objects]


@pytest.mark.parametrize("name", ["dinner_vanilla", "dinner_lefthanded", "office_vanilla", "office_lefthanded"])
def test_scattered_vlm_like_scenes_are_refined_into_functional_ones(name, domains):
    domain = domains[name]
    rng = np.random.default_rng(11)
    half = np.array([domain.workspace.width, domain.workspace.height]) / 2
    r = refiner(domain)
    accepted = 0
    for k in range(15):
        objs = sample_objects(domain, rng)
        sizes = np.array([[o.width, o.height] for o in objs])
        xy = rng.uniform(-1, 1, (len(objs), 2)) * (half - sizes / 2)
        outcome = r.refine(Scene(f"s{k}", [o.moved(*p) for o, p in zip(objs, xy)]))
        if outcome.accepted:
            accepted += 1
            assert keeps_everything(outcome.scene, domain)
        else:
            assert outcome.reason == "no functional layout without overlaps fits in the workspace"
    assert accepted >= 14


@pytest.mark.parametrize("name", ["dinner_vanilla", "dinner_lefthanded", "office_vanilla", "office_lefthanded"])
def test_scenes_that_are_already_fine_barely_move(name, domains):
    domain = domains[name]
    rng = np.random.default_rng(3)
    r = refiner(domain)
    for k in range(8):
        # A functional layout, nudged by up to 1 cm (where it stays fine) so it is no canonical one.
        good = functional_scene(domain, sample_objects(domain, rng), f"s{k}")
        nudged = good.with_positions(good.positions() + rng.uniform(-0.01, 0.01, (len(good), 2)))
        if keeps_everything(nudged, domain):
            good = nudged
        outcome = r.refine(good)
        assert outcome.accepted
        assert max(outcome.displacement()) < 1e-4, outcome.moved  # rounding to 0.1 mm only


def test_the_vlm_diversity_survives_refinement(dinner_left):
    """Two wrong-handed detections of the same objects stay different after refinement."""
    objs = [O("plate", 0.26, 0.26), O("fork", 0.03, 0.18), O("knife", 0.02, 0.21)]
    a = Scene("a", [objs[0].moved(0.0, 0.0), objs[1].moved(-0.2, 0.0), objs[2].moved(0.2, 0.0)])
    b = Scene("b", [objs[0].moved(-0.1, -0.1), objs[1].moved(-0.3, -0.05), objs[2].moved(0.05, 0.05)])
    r = refiner(dinner_left)
    ra, rb = r.refine(a).scene, r.refine(b).scene
    assert keeps_everything(ra, dinner_left) and keeps_everything(rb, dinner_left)
    assert np.abs(ra.positions() - rb.positions()).max() > 0.05
    # The plate, already fine, stays where the VLM put it.
    assert ra.objects[0].x == 0.0 and rb.objects[0].y == -0.1


@pytest.mark.parametrize("name", ["dinner_vanilla", "dinner_lefthanded", "office_vanilla", "office_lefthanded"])
def test_text_only_layouts_are_functional_and_identical_for_the_same_objects(name, domains):
    domain = domains[name]
    rng = np.random.default_rng(5)
    r = refiner(domain)
    for k in range(6):
        objs = sample_objects(domain, rng)
        first = r.layout_from_objects(f"a{k}", objs)
        again = r.layout_from_objects(f"b{k}", objs)
        assert first.accepted and keeps_everything(first.scene, domain)
        assert first.scene.positions().tolist() == again.scene.positions().tolist()
        assert np.array_equal(canonical_layout(domain, [o.category for o in objs], np.array([[o.width, o.height] for o in objs])),
                              canonical_layout(domain, [o.category for o in objs], np.array([[o.width, o.height] for o in objs])))


def test_text_only_sizes_come_from_the_prompt_seed(dinner):
    a = text_only_objects({"plate": 1, "fork": 2}, dinner, 42)
    b = text_only_objects({"plate": 1, "fork": 2}, dinner, 42)
    c = text_only_objects({"plate": 1, "fork": 2}, dinner, 43)
    assert a == b and a != c
    assert [o.category for o in a] == ["plate", "fork", "fork"]
    spec = dinner.vocabulary["fork"]
    assert all(spec.width[0] <= o.width <= spec.width[1] and spec.height[0] <= o.height <= spec.height[1] for o in a[1:])


def test_the_reasoner_reads_only_the_messages(domains):
    """The served reasoner knows all domains and picks one from the request's JSON alone."""
    reasoner = RulesReasoner(list(domains.values()))
    scene = Scene("s", [O("monitor", 0.55, 0.2, 0, 0.2, 0.9), O("keyboard", 0.43, 0.14, 0, -0.1, 0.9),
                        O("mouse", 0.065, 0.11, 0.35, -0.1, 0.9)])
    for name, side in (("office_vanilla", 1), ("office_lefthanded", -1)):
        answer = reasoner.answer(build_messages("refine", domains[name], scene.objects))
        mouse = next(o for o in answer.objects if o.category == "mouse")
        assert side * mouse.x > 0
    assert read_request(build_messages("refine", domains["office_vanilla"], scene.objects)).handedness == "right"


def sampled(domain, temperature, seed) -> Refiner:
    return Refiner(RulesBackend([domain], temperature=temperature, seed=seed), domain)


@pytest.mark.parametrize("name", ["dinner_vanilla", "dinner_lefthanded", "office_vanilla", "office_lefthanded"])
def test_text_only_layouts_sampled_at_a_temperature_still_keep_everything(name, domains):
    """Every sampled layout keeps the rules, lies inside the workspace and overlaps nothing,
    up to twice the highest temperature a chat API takes as usual (1)."""
    domain = domains[name]
    rng = np.random.default_rng(11)
    for temperature in (0.5, 2.0):
        r = sampled(domain, temperature, seed=3)
        for k in range(15):
            out = r.layout_from_objects(f"s{k}", sample_objects(domain, rng))
            assert out.accepted and keeps_everything(out.scene, domain), (temperature, k, out.reason)


def test_a_sampled_layout_is_reproducible_and_varies_with_the_seed(dinner):
    """One request and one seed give one answer (as the cache key says); seeds give others,
    as a chat model at temperature > 0 does; temperature 0 is the template whatever the seed."""
    objs = sample_objects(dinner, np.random.default_rng(2))
    at = {(t, seed): sampled(dinner, t, seed).layout_from_objects("s", objs).scene.positions().round(4).tobytes()
          for t in (0.0, 0.7) for seed in range(8)}
    assert at[(0.7, 1)] == sampled(dinner, 0.7, 1).layout_from_objects("s", objs).scene.positions().round(4).tobytes()
    assert len({at[(0.0, seed)] for seed in range(8)}) == 1
    assert len({at[(0.7, seed)] for seed in range(8)}) == 8
    assert at[(0.0, 0)] == refiner(dinner).layout_from_objects("s", objs).scene.positions().round(4).tobytes()


def test_temperature_spreads_the_text_only_layouts(office):
    """The mean distance between the layouts of one object list grows with the temperature."""
    from lvdiffusor.dataset_variants import layout_distance

    objs = sample_objects(office, np.random.default_rng(4))

    def spread(t: float) -> float:
        scenes = [sampled(office, t, seed).layout_from_objects(f"s{seed}", objs).scene for seed in range(6)]
        return float(np.mean([layout_distance(a, b) for k, a in enumerate(scenes) for b in scenes[k + 1:]]))

    assert spread(0.0) == 0.0 < spread(0.3) < spread(1.0)
