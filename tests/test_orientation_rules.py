"""Orientation rules (issue 30, refine): the kinds aligned, parallel_to and faces, defined once in
`Rule`; their check; the protocol's yaw; the reasoner that turns what breaks them; the cache of
an older protocol; the datasets' share of objects near their rule's yaw."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from pydantic import ValidationError

from lvdiffusor import geometry
from lvdiffusor.dataset_variants import layout_statistics
from lvdiffusor.domains import Domain, Rule
from lvdiffusor.functional import check_orientation, check_rules
from lvdiffusor.llm import AnswerCache, CacheError, Refiner, RulesBackend
from lvdiffusor.llm.examples import load_example
from lvdiffusor.llm.protocol import (
    PROTOCOL,
    AnswerError,
    answer_schema,
    build_messages,
    items_block,
    parse_answer,
    read_request,
    yaw_degrees,
)
from lvdiffusor.llm.rules import orient
from lvdiffusor.scene import Scene
from lvdiffusor.scene import SceneObject as O

DEG = math.pi / 180.0


# ----------------------------------------------------------------------------- the rule kinds


@pytest.mark.parametrize("fields,message", [
    ({"kind": "aligned", "object": "fork", "anchor": "plate", "tolerance_deg": 10}, "takes no `anchor`"),
    ({"kind": "parallel_to", "object": "knife", "tolerance_deg": 10}, "needs an `anchor`"),
    ({"kind": "faces", "object": "cup", "tolerance_deg": 10}, "`side` is required"),
    ({"kind": "aligned", "object": "fork"}, "`tolerance_deg` is required"),
    ({"kind": "side", "object": "fork", "anchor": "plate", "side": "dominant", "tolerance_deg": 5}, "only for them"),
    ({"kind": "aligned", "object": "fork", "tolerance_deg": 120}, "less than or equal to 90"),
])
def test_a_malformed_orientation_rule_is_named(fields, message):
    with pytest.raises(ValidationError, match=message):
        Rule(**fields)


def _domain_with(dinner: Domain, **changes) -> dict:
    block = dinner.model_dump()
    block.update(changes)
    return block


@pytest.mark.parametrize("rules,message", [
    ([{"kind": "aligned", "object": "plate", "tolerance_deg": 10}], "looks the same at every yaw"),
    ([{"kind": "faces", "object": "fork", "side": "dominant", "tolerance_deg": 10}], "needs a heading"),
    ([{"kind": "side", "object": "fork", "anchor": "plate", "side": "dominant"}], "belong in the other list"),
    ([{"kind": "aligned", "object": "teapot", "tolerance_deg": 10}], "outside the vocabulary"),
])
def test_a_domain_refuses_orientation_rules_that_cannot_mean_anything(dinner, rules, message):
    with pytest.raises(ValidationError, match=message):
        Domain.model_validate(_domain_with(dinner, orientation_rules=rules))


def test_a_domain_refuses_an_orientation_kind_among_its_position_rules(dinner):
    rules = [r.model_dump() for r in dinner.rules] + [{"kind": "aligned", "object": "fork", "tolerance_deg": 10}]
    with pytest.raises(ValidationError, match="belong in the other list"):
        Domain.model_validate(_domain_with(dinner, rules=rules))


def test_aligned_compares_modulo_the_symmetry():
    rule = Rule(kind="aligned", object="fork", tolerance_deg=10)
    for yaw, ok in ((0.0, True), (9.9, True), (10.1, False), (-9.0, True), (180.0, True), (175.0, True),
                    (90.0, False), (-171.0, True), (-169.0, False)):
        assert rule.holds(O("fork", 0.03, 0.18, 0, 0, yaw=yaw * DEG), None, "right", "pi") is ok, yaw


def test_parallel_to_follows_the_anchor_whichever_way_it_points():
    rule = Rule(kind="parallel_to", object="knife", anchor="fork", tolerance_deg=10)
    fork = O("fork", 0.03, 0.18, 0, 0, yaw=30 * DEG)
    assert rule.holds(O("knife", 0.02, 0.21, 0, 0, yaw=200 * DEG), fork, "right", "pi")  # 20 mod 180: 10 off
    assert not rule.holds(O("knife", 0.02, 0.21, 0, 0, yaw=0.0), fork, "right", "pi")
    assert rule.target_yaw("right", fork) == pytest.approx(30 * DEG)


def test_faces_points_the_handle_to_the_hand():
    rule = Rule(kind="faces", object="cup", side="dominant", tolerance_deg=10)
    right, left = O("cup", 0.11, 0.085, 0, 0, yaw=0.0), O("cup", 0.11, 0.085, 0, 0, yaw=math.pi)
    assert rule.holds(right, None, "right", "none") and not rule.holds(left, None, "right", "none")
    assert rule.holds(left, None, "left", "none") and not rule.holds(right, None, "left", "none")
    assert rule.target_yaw("left") == pytest.approx(math.pi)
    assert rule.label() == "cup_faces_dominant"
    assert "points to the left" in rule.sentence("left")


def test_the_scenarios_declare_orientation_rules_and_the_functional_accuracy_keeps_to_positions(domains):
    for d in domains.values():
        kinds = {r.kind for r in d.orientation_rules}
        assert kinds >= {"aligned", "faces"}, d.name
        assert all(not r.is_orientation for r in d.rules), d.name
    dinner = domains["dinner_lefthanded"]
    scene = Scene("s", [O("plate", 0.26, 0.26, 0.0, 0.0), O("fork", 0.03, 0.18, 0.2, 0.0, yaw=40 * DEG),
                        O("knife", 0.02, 0.21, -0.2, 0.0), O("cup", 0.11, 0.085, -0.3, 0.2)])
    orientation = check_orientation(scene, dinner)
    assert orientation == {"fork_aligned": False, "knife_parallel_to_fork": False, "cup_faces_dominant": False}
    assert not set(orientation) & set(check_rules(scene, dinner))


# ----------------------------------------------------------------------------- geometry


def test_a_half_turned_box_covers_its_upright_box_to_the_bit():
    rng = np.random.default_rng(0)
    xy_a, xy_b = rng.uniform(-0.3, 0.3, (200, 2)), rng.uniform(-0.3, 0.3, (200, 2))
    size_a, size_b = rng.uniform(0.02, 0.3, (200, 2)), rng.uniform(0.02, 0.3, (200, 2))
    upright = geometry.overlap_area(xy_a, size_a, 0.0, xy_b, size_b, 0.0)
    assert np.array_equal(geometry.overlap_area(xy_a, size_a, math.pi, xy_b, size_b, -math.pi), upright)
    assert np.array_equal(geometry.aabb_half_extents(size_a, math.pi), size_a / 2.0)


# ----------------------------------------------------------------------------- the protocol


def test_the_request_carries_each_detected_yaw_in_degrees(dinner):
    objects = [O("plate", 0.26, 0.26, 0.0, 0.0), O("fork", 0.03, 0.18, -0.2, 0.0, 0.9, yaw=-14 * DEG)]
    block = items_block("refine", dinner, objects)
    assert [it["yaw_deg"] for it in block["items"]] == [0.0, -14.0]
    request = read_request(build_messages("refine", dinner, objects))
    assert request.item_objects()[1].yaw == pytest.approx(-14 * DEG)
    assert "yaw_deg" not in json.dumps(items_block("layout", dinner, objects)["items"])


def test_yaw_degrees_wraps_into_one_turn():
    assert yaw_degrees(math.pi) == -180.0 and yaw_degrees(-math.pi) == -180.0
    assert yaw_degrees(3 * math.pi / 2) == -90.0 and yaw_degrees(-1e-9) == 0.0
    assert math.copysign(1.0, yaw_degrees(-1e-9)) == 1.0


def test_an_answer_without_yaw_reads_as_yaw_0_and_the_schema_asks_for_it():
    text = json.dumps({"requirements": "", "objects": [{"id": 0, "category": "plate", "width": 0.26, "height": 0.26,
                                                         "x": 0.0, "y": 0.0}], "removed": [], "rejection": None})
    assert parse_answer(text).objects[0].yaw_deg == 0.0
    kept = answer_schema()["$defs"]["KeptItem"]
    assert "yaw_deg" in kept["required"] and "default" not in kept["properties"]["yaw_deg"]


@pytest.mark.parametrize("bad", ["1e300", "NaN", "720", "-361"])
def test_a_bad_answer_yaw_is_refused_with_its_field(bad):
    text = ('{"requirements": "", "objects": [{"id": 0, "category": "plate", "width": 0.26, "height": 0.26, '
            f'"x": 0.0, "y": 0.0, "yaw_deg": {bad}}}], "removed": [], "rejection": null}}')
    with pytest.raises(AnswerError, match=r"objects\.0\.yaw_deg|not valid JSON"):
        parse_answer(text)


# ----------------------------------------------------------------------------- the reasoner


def test_orient_squares_up_what_a_rule_covers_and_keeps_the_rest(domains):
    office = domains["office_vanilla"]
    cats = ["keyboard", "mouse", "phone", "mug", "monitor"]
    yaws = orient(office, cats, [4 * DEG, 18 * DEG, 25 * DEG, math.pi, 0.0])
    assert yaws == pytest.approx([0.0, 0.0, 25 * DEG, 0.0, 0.0])  # the phone has no rule
    dinner = domains["dinner_lefthanded"]
    yaws = orient(dinner, ["fork", "knife", "spoon", "cup"], [14 * DEG, 0.0, 3 * DEG, 0.0])
    assert yaws == pytest.approx([0.0, 0.0, 0.0, -math.pi])
    # The knife follows the fork as squared up, and the spoon the knife.
    yaws = orient(dinner, ["knife", "spoon"], [30 * DEG, 40 * DEG])  # no fork: the knife keeps its yaw
    assert yaws == pytest.approx([30 * DEG, 30 * DEG])


def _refiner(domain):
    return Refiner(RulesBackend([domain], temperature=0.0, seed=0), domain)


def test_refinement_turns_the_askew_and_the_handle_and_keeps_them_apart(domains):
    dinner = domains["dinner_lefthanded"]
    scene = Scene("s", [O("plate", 0.26, 0.26, 0.0, -0.1, 0.95), O("fork", 0.028, 0.185, 0.19, -0.1, 0.9, yaw=25 * DEG),
                        O("knife", 0.021, 0.215, -0.17, -0.1, 0.9), O("saucer", 0.14, 0.14, -0.3, 0.15, 0.9),
                        O("cup", 0.11, 0.085, -0.3, 0.15, 0.9)])
    out = _refiner(dinner).refine(scene)
    assert out.accepted, out.reason
    assert all(check_orientation(out.scene, dinner).values()), check_orientation(out.scene, dinner)
    by_cat = {o.category: o for o in out.scene.objects}
    assert by_cat["fork"].yaw == pytest.approx(0.0) and abs(by_cat["cup"].yaw) == pytest.approx(math.pi)
    assert all(check_rules(out.scene, dinner).values())
    moved = json.loads(out.scene.meta["moved"])
    assert {m["from"]: m["dyaw_deg"] for m in moved.values()}[1] == -25.0


def test_a_turned_object_without_a_rule_keeps_its_yaw_and_no_box_overlaps(domains):
    office = domains["office_vanilla"]
    scene = Scene("s", [O("monitor", 0.55, 0.2, 0.0, 0.25, 0.95), O("keyboard", 0.43, 0.14, 0.0, -0.12, 0.93),
                        O("mouse", 0.065, 0.11, 0.3, -0.12, 0.9), O("phone", 0.075, 0.15, -0.3, -0.12, 0.9, yaw=35 * DEG),
                        O("book", 0.17, 0.24, -0.4, -0.1, 0.9, yaw=-20 * DEG)])
    out = _refiner(office).refine(scene)
    assert out.accepted, out.reason
    yaws = {o.category: o.yaw for o in out.scene.objects}
    assert yaws["phone"] == pytest.approx(35 * DEG) and yaws["book"] == pytest.approx(-20 * DEG)
    from lvdiffusor.functional import has_collision, out_of_workspace

    assert not has_collision(out.scene, office) and not out_of_workspace(out.scene, office)


def test_text_only_layouts_carry_the_rules_yaws(domains):
    dinner = domains["dinner_lefthanded"]
    objects = [O("plate", 0.26, 0.26), O("fork", 0.028, 0.185), O("knife", 0.021, 0.215), O("saucer", 0.14, 0.14),
               O("cup", 0.11, 0.085)]
    out = _refiner(dinner).layout_from_objects("t", objects)
    assert out.accepted, out.reason
    assert all(check_orientation(out.scene, dinner).values())
    assert {o.category: abs(o.yaw) for o in out.scene.objects}["cup"] == pytest.approx(math.pi)


def test_the_in_context_examples_keep_the_orientation_rules(root, domains):
    for d in domains.values():
        ex = load_example(root / "conf" / "llm" / "examples", d)
        answer = Scene("ex", [ex.items[o.id].moved(o.x, o.y).turned(o.yaw) for o in ex.answer.objects])
        assert all(check_orientation(answer, d).values()), (d.name, check_orientation(answer, d))
        assert any(ex.items[o.id].yaw != o.yaw for o in ex.answer.objects), f"{d.name}: the example turns nothing"


# ----------------------------------------------------------------------------- cache and statistics


def test_a_replay_of_an_older_protocols_cache_says_why_it_misses(tmp_path, dinner_left):
    folder = tmp_path / "refine"
    folder.mkdir()
    (folder / ("0" * 64 + ".json")).write_text(json.dumps({"key": "0" * 64, "model": "m", "base_url": "u",
                                                            "answer": {}}))
    with pytest.raises(CacheError, match=f"answers of protocol 1, asked before protocol {PROTOCOL}"):
        AnswerCache(folder, "replay").get("f" * 64, "scene s0")
    cache = AnswerCache(tmp_path / "new", "replay_or_call")
    cache.put("a" * 64, {"x": 1}, "m", "u")
    assert json.loads(cache.path("a" * 64).read_text())["protocol"] == PROTOCOL


def test_the_statistics_give_the_share_near_the_rules_yaw(domains):
    dinner = domains["dinner_vanilla"]
    base = [O("plate", 0.26, 0.26, 0.0, 0.0), O("knife", 0.021, 0.215, 0.2, 0.0)]
    scenes = [Scene("a", [*base, O("fork", 0.028, 0.185, -0.2, 0.0, yaw=5 * DEG)]),
              Scene("b", [*base, O("fork", 0.028, 0.185, -0.2, 0.0, yaw=45 * DEG)])]
    stats = layout_statistics(scenes, dinner)
    # a: fork and knife within 10 degrees; b: the fork 45 off, the knife 45 off its fork.
    assert stats["within_10deg_rate"] == pytest.approx(0.5)
    assert stats["orientation_rules"]["fork_aligned"] == pytest.approx(0.5)
    assert stats["orientation_rules"]["knife_parallel_to_fork"] == pytest.approx(0.5)
    assert stats["orientation_rules"]["cup_faces_dominant"] is None


@pytest.mark.parametrize("value,message", [
    ("NaN", "must be a finite number"), ('"0.5"', "must be a finite number"), ("1e300", "float32's range"),
    ("90", r"within one turn .*got 90 \(degrees\?\)"), ("-7", "within one turn"),
])
def test_a_bad_yaw_in_a_scene_file_is_one_line_naming_scene_and_field(tmp_path, value, message):
    from lvdiffusor.scenefile import InputError, read_scenes

    path = tmp_path / "in.json"
    path.write_text('{"scenes": [{"id": "s1", "objects": [{"category": "plate", "width": 0.26, "height": 0.26, '
                    f'"x": 0, "y": 0, "yaw": {value}}}]}}]}}')
    with pytest.raises(InputError, match=message) as err:
        read_scenes(path)
    assert "scene 's1'" in str(err.value) or "scene s1" in str(err.value)
    assert "'yaw'" in str(err.value) and "\n" not in str(err.value)


# ----------------------------------------------------------------------------- footprints


def test_a_positions_only_model_places_footprints(dinner):
    from test_diffusion import upright

    from lvdiffusor.diffusion.batching import pad_scenes

    objs = [O("plate", 0.26, 0.26, 0.0, 0.0), O("cup", 0.11, 0.085, 0.3, 0.1, yaw=math.pi),
            O("spoon", 0.036, 0.155, 0.0, 0.2, yaw=math.pi / 2), O("knife", 0.02, 0.21, 0.2, 0.0, yaw=10 * DEG)]
    scene = Scene("s", objs)
    fp = scene.footprints()
    assert np.array_equal(fp[:2], scene.sizes()[:2])  # upright and half-turned boxes: their own, to the bit
    assert fp[2] == pytest.approx([0.155, 0.036])
    assert fp[3, 0] == pytest.approx(0.02 * math.cos(10 * DEG) + 0.21 * math.sin(10 * DEG))
    padded = pad_scenes([scene], dinner.categories, dinner.ws.half_extent, dinner.max_objects, **upright(dinner.categories))
    assert padded.sizes[0, :4].numpy() * dinner.ws.half_extent == pytest.approx(fp.astype(np.float32), rel=1e-6)


def test_the_goal_repair_keeps_turned_boxes_apart(dinner):
    from lvdiffusor.functional import has_collision
    from lvdiffusor.sim.goal_repair import repair_goal

    scene = Scene("s", [O("plate", 0.26, 0.26, 0.0, -0.1), O("fork", 0.028, 0.185, -0.19, -0.1),
                        O("knife", 0.021, 0.215, 0.17, -0.1, yaw=30 * DEG)])
    goal = np.array([[0.0, -0.1], [-0.19, -0.1], [0.15, -0.1]])  # the turned knife's corner on the plate
    assert has_collision(scene.with_positions(goal), dinner)
    repaired = repair_goal(dinner, scene, np.column_stack([goal, scene.yaws()]))
    assert repaired.changed and not has_collision(scene.with_poses(repaired.goal), dinner)
