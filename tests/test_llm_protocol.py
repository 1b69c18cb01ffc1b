"""The chain-of-thought protocol: one fresh exchange per scene, strict answers, bounded re-asks.

Every malformed answer is fed, one by one, through a scripted backend: the driver must re-ask
with the validation error and accept the corrected answer, or reject the scene with the reason
after `max_reasks` re-asks, never crash and never evaluate the text.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from lvdiffusor.llm import AnswerError, ExampleError, Refiner, load_example, validate_answer
from lvdiffusor.llm.protocol import (
    answer_schema,
    build_messages,
    parse_answer,
    read_request,
    strip_fences,
)
from lvdiffusor.scene import Scene
from lvdiffusor.scene import SceneObject as O

EXAMPLES = Path(__file__).resolve().parents[1] / "conf" / "llm" / "examples"


class Scripted:
    """A backend that answers from a list, and remembers every conversation it was sent."""

    label = "scripted"
    base_url = "test://scripted"
    model = "scripted-1"
    temperature = 0.0
    seed = 0

    def __init__(self, answers):
        self.answers = list(answers)
        self.calls: list[list[dict]] = []

    def complete(self, messages, schema):
        self.calls.append([dict(m) for m in messages])
        return self.answers.pop(0) if len(self.answers) > 1 else self.answers[0]


def right_handed_setting(scene_id="s0"):
    """A right-handed dinner setting: wrong for a left-handed user."""
    return Scene(scene_id, [
        O("plate", 0.26, 0.26, 0.0, -0.02, 0.95),
        O("fork", 0.03, 0.18, -0.17, -0.02, 0.9),
        O("knife", 0.02, 0.21, 0.16, -0.02, 0.9),
    ])


def good_answer(x_fork=0.17, x_knife=-0.16) -> dict:
    return {
        "requirements": "The fork lies right of the plate, the knife left of it.",
        "objects": [
            {"id": 0, "category": "plate", "width": 0.26, "height": 0.26, "x": 0.0, "y": -0.02},
            {"id": 1, "category": "fork", "width": 0.03, "height": 0.18, "x": x_fork, "y": -0.02},
            {"id": 2, "category": "knife", "width": 0.02, "height": 0.21, "x": x_knife, "y": -0.02},
        ],
        "removed": [],
        "rejection": None,
    }


def bad(**change) -> str:
    a = good_answer()
    for k, v in change.items():
        obj, field = k.split("__")
        a["objects"][int(obj[1:])][field] = v
    return json.dumps(a)


GOOD = json.dumps(good_answer())
MALFORMED = {
    "not JSON": ("Sure! Here is the layout: plate at the centre.", "not valid JSON"),
    "wrong schema": (json.dumps({"layout": []}), "does not match the schema"),
    "extra field": (json.dumps(good_answer() | {"confidence": 0.9}), "does not match the schema"),
    "unknown category": (bad(o1__category="spork"), "not in the vocabulary"),
    "relabelled item": (bad(o1__category="spoon"), "item 1 is a fork, not a spoon"),
    "changed size": (bad(o0__width=0.3), "changed size"),
    "outside the workspace": (bad(o1__x=0.44), "leaves the workspace"),
    "NaN": (GOOD.replace('"x": 0.17', '"x": NaN'), "finite number"),
    "code in the answer": ("__import__('os').system('echo pwned')", "not valid JSON"),
}


@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_each_malformed_answer_is_reasked_with_its_error(name, dinner_left):
    text, error = MALFORMED[name]
    backend = Scripted([text, GOOD])
    outcome = Refiner(backend, dinner_left, max_reasks=2).refine(right_handed_setting())
    assert outcome.accepted, outcome.reason
    assert outcome.reasks == 1
    assert len(backend.calls) == 2
    # The re-ask carries the bad answer and the validation error, in the same fresh exchange.
    reask = backend.calls[1]
    assert reask[:-2] == backend.calls[0]
    assert reask[-2] == {"role": "assistant", "content": text}
    assert error in reask[-1]["content"]
    assert [o.x for o in outcome.scene.objects] == [0.0, 0.17, -0.16]


@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_a_scene_that_stays_malformed_is_rejected_with_its_reason(name, dinner_left):
    text, error = MALFORMED[name]
    backend = Scripted([text])
    outcome = Refiner(backend, dinner_left, max_reasks=2).refine(right_handed_setting())
    assert not outcome.accepted
    assert len(backend.calls) == 3  # the first ask and max_reasks re-asks, no more
    assert outcome.reasks == 2
    assert outcome.reason.startswith("invalid answer after 2 re-asks") and error in outcome.reason
    # Every attempt is in the transcript, with its error.
    assert [r["attempt"] for r in outcome.transcript] == [0, 1, 2]
    assert all(error in r["error"] for r in outcome.transcript)


def test_fenced_json_is_accepted_without_a_reask(dinner_left):
    backend = Scripted(["```json\n" + GOOD + "\n```"])
    outcome = Refiner(backend, dinner_left).refine(right_handed_setting())
    assert outcome.accepted and outcome.reasks == 0
    assert strip_fences("```\n{}\n```") == "{}" and strip_fences("  {} ") == "{}"


def test_zero_reasks_rejects_at_the_first_bad_answer(dinner_left):
    backend = Scripted([MALFORMED["NaN"][0], GOOD])
    outcome = Refiner(backend, dinner_left, max_reasks=0).refine(right_handed_setting())
    assert not outcome.accepted and len(backend.calls) == 1


def test_a_backend_rejection_is_kept_as_the_reason(dinner_left):
    answer = {"requirements": "r", "objects": [], "removed": [], "rejection": "missing required object: fork"}
    outcome = Refiner(Scripted([json.dumps(answer)]), dinner_left).refine(right_handed_setting())
    assert not outcome.accepted and outcome.reason == "missing required object: fork"


@pytest.mark.parametrize(
    "objects, removed, error",
    [
        ("dup", [], "appears twice"),
        ("drop", [], "neither kept nor removed"),
        ("ok", [{"id": 7, "reason": "x"}], "id 7 is not one of the items"),
    ],
)
def test_ids_must_cover_every_item_once(objects, removed, error, dinner_left):
    a = good_answer()
    if objects == "dup":
        a["objects"][2] = dict(a["objects"][1])
    elif objects == "drop":
        a["objects"].pop()
    a["removed"] = removed
    messages = build_messages("refine", dinner_left, right_handed_setting().objects)
    with pytest.raises(AnswerError, match=error):
        validate_answer(json.dumps(a), read_request(messages), dinner_left)


def test_the_schema_is_strict(dinner_left):
    schema = answer_schema()
    assert schema["additionalProperties"] is False
    assert set(schema["required"]) == {"requirements", "objects", "removed", "rejection"}
    kept = schema["$defs"]["KeptItem"]
    assert kept["additionalProperties"] is False
    assert set(kept["required"]) == {"id", "category", "width", "height", "x", "y", "yaw_deg"}
    with pytest.raises(AnswerError, match="objects.0.x"):
        parse_answer(bad(o0__x="left of the fork"))
    with pytest.raises(AnswerError, match="must be a JSON object"):
        parse_answer("[1, 2]")


def test_one_fresh_exchange_per_scene(dinner_left):
    backend = Scripted([GOOD])
    refiner = Refiner(backend, dinner_left, example=load_example(EXAMPLES, dinner_left))
    for k in range(3):
        refiner.refine(right_handed_setting(f"s{k}"))
    # system, example user + assistant, the scene: the same length for every scene, never growing.
    assert [len(c) for c in backend.calls] == [4, 4, 4]
    assert [m["role"] for m in backend.calls[0]] == ["system", "user", "assistant", "user"]
    assert backend.calls[0] == backend.calls[2]


def test_the_request_carries_both_phases_and_the_items(dinner_left):
    scene = right_handed_setting()
    messages = build_messages("refine", dinner_left, scene.objects)
    text = messages[-1]["content"]
    assert "left-handed user" in text and "Phase 1" in text and "Phase 2" in text
    assert "delete the redundant" in text
    request = read_request(messages)
    assert (request.task, request.scenario, request.handedness) == ("refine", "dinner", "left")
    assert request.workspace == (0.9, 0.6)
    assert [(i["id"], i["category"], i["x"], i["width"]) for i in request.items] == [
        (0, "plate", 0.0, 0.26), (1, "fork", -0.17, 0.03), (2, "knife", 0.16, 0.02)]
    layout = read_request(build_messages("layout", dinner_left, [O("plate", 0.26, 0.26)]))
    assert layout.task == "layout" and "x" not in layout.items[0]
    assert math.isnan(layout.item_objects()[0].x)


def test_each_scenario_and_handedness_has_its_own_checked_example(domains):
    from lvdiffusor.functional import has_collision, is_functional

    paths = set()
    for domain in domains.values():
        example = load_example(EXAMPLES, domain)
        paths.add(example.path.name)
        kept = Scene("ex", [example.items[o.id].moved(o.x, o.y).turned(o.yaw) for o in example.answer.objects])
        assert is_functional(kept, domain) and not has_collision(kept, domain)
        assert example.answer.removed or len(example.items) == len(example.answer.objects)
        user, assistant = example.pair("layout", domain)
        assert json.loads(assistant)["removed"] == []
    assert paths == {"dinner_right.yaml", "dinner_left.yaml", "office_right.yaml", "office_left.yaml"}


def test_a_broken_example_is_named(tmp_path, dinner_left):
    text = (EXAMPLES / "dinner_left.yaml").read_text().replace("x: 0.21,  y: -0.05,", "x: 0.5,  y: -0.05,")
    (tmp_path / "dinner_left.yaml").write_text(text)
    with pytest.raises(ExampleError, match=r"dinner_left\.yaml: the answer breaks the protocol: .*leaves the workspace"):
        load_example(tmp_path, dinner_left)
    with pytest.raises(ExampleError, match="no in-context example"):
        load_example(tmp_path / "missing", dinner_left)
