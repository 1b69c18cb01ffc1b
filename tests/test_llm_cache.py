"""The answer cache: content-addressed, validated answers only, hit / miss / replay."""

from __future__ import annotations

import json

import pytest

from lvdiffusor.llm import AnswerCache, CacheError, Refiner, request_key
from lvdiffusor.scene import Scene
from lvdiffusor.scene import SceneObject as O

GOOD = {
    "requirements": "fork right, knife left",
    "objects": [
        {"id": 0, "category": "plate", "width": 0.26, "height": 0.26, "x": 0.0, "y": 0.0},
        {"id": 1, "category": "fork", "width": 0.03, "height": 0.18, "x": 0.17, "y": 0.0},
        {"id": 2, "category": "knife", "width": 0.02, "height": 0.21, "x": -0.16, "y": 0.0},
    ],
    "removed": [],
    "rejection": None,
}


class Counting:
    label = "counting"
    base_url = "test://counting"
    model = "counting-1"
    temperature = 0.0
    seed = 0

    def __init__(self, text: str | None = None):
        self.text = json.dumps(GOOD) if text is None else text
        self.calls = 0

    def complete(self, messages, schema):
        self.calls += 1
        return self.text


class Forbidden(Counting):
    def complete(self, messages, schema):
        raise AssertionError("replay must not call the backend")


def scene(scene_id="s0", x_fork=-0.17):
    return Scene(scene_id, [O("plate", 0.26, 0.26, 0.0, 0.0, 0.9), O("fork", 0.03, 0.18, x_fork, 0.0, 0.9),
                            O("knife", 0.02, 0.21, 0.16, 0.0, 0.9)])


def test_the_key_is_the_sha256_of_the_canonical_request():
    a = {"base_url": "u", "model": "m", "messages": [{"role": "user", "content": "hi"}], "temperature": 0.0, "seed": 0,
         "schema": {}}
    b = dict(reversed(list(a.items())))
    assert request_key(a) == request_key(b) and len(request_key(a)) == 64
    for change in ({"seed": 1}, {"model": "m2"}, {"base_url": "v"}, {"temperature": 0.5}, {"schema": {"x": 1}},
                   {"messages": [{"role": "user", "content": "hi!"}]}):
        assert request_key(a | change) != request_key(a)


def test_miss_then_hit(tmp_path, dinner_left):
    backend = Counting()
    first = Refiner(backend, dinner_left, cache_root=tmp_path).refine(scene())
    assert not first.cache_hit and backend.calls == 1
    files = list((tmp_path / "refine").glob("*.json"))
    assert len(files) == 1 and files[0].stem == first.transcript[0]["cache_key"]
    again = Refiner(backend, dinner_left, cache_root=tmp_path).refine(scene())
    assert again.cache_hit and backend.calls == 1
    assert again.scene.positions().tolist() == first.scene.positions().tolist()
    assert again.transcript[0]["source"] == "cache"
    # Another scene is another request: a miss.
    other = Refiner(backend, dinner_left, cache_root=tmp_path).refine(scene("s1", x_fork=-0.2))
    assert not other.cache_hit and backend.calls == 2


def test_replay_fails_on_a_miss_and_never_calls(tmp_path, dinner_left):
    with pytest.raises(CacheError, match=r"no cached answer for scene s0 .*llm\.cache=replay never calls the LLM"):
        Refiner(Forbidden(), dinner_left, cache_root=tmp_path, cache_mode="replay").refine(scene())
    Refiner(Counting(), dinner_left, cache_root=tmp_path).refine(scene())
    replayed = Refiner(Forbidden(), dinner_left, cache_root=tmp_path, cache_mode="replay").refine(scene())
    assert replayed.accepted and replayed.cache_hit


def test_call_mode_always_asks(tmp_path, dinner_left):
    backend = Counting()
    for _ in range(2):
        Refiner(backend, dinner_left, cache_root=tmp_path, cache_mode="call").refine(scene())
    assert backend.calls == 2


def test_only_validated_answers_are_stored(tmp_path, dinner_left):
    out = Refiner(Counting("not json"), dinner_left, cache_root=tmp_path, max_reasks=1).refine(scene())
    assert not out.accepted
    assert not (tmp_path / "refine").exists() or not list((tmp_path / "refine").iterdir())


def test_text_only_answers_have_their_own_folder(tmp_path, dinner_left):
    from lvdiffusor.llm import RulesBackend

    r = Refiner(RulesBackend([dinner_left], temperature=0.0, seed=0), dinner_left, cache_root=tmp_path)
    r.layout_from_objects("t0", [O("plate", 0.26, 0.26), O("fork", 0.03, 0.18), O("knife", 0.02, 0.21)])
    assert len(list((tmp_path / "text_only").glob("*.json"))) == 1
    assert not (tmp_path / "refine").exists()


def test_a_corrupt_entry_is_named(tmp_path, dinner_left):
    first = Refiner(Counting(), dinner_left, cache_root=tmp_path).refine(scene())
    path = tmp_path / "refine" / f"{first.transcript[0]['cache_key']}.json"
    path.write_text("{truncated")
    with pytest.raises(CacheError, match=path.name):
        Refiner(Counting(), dinner_left, cache_root=tmp_path).refine(scene())


def test_unknown_mode_is_refused(tmp_path):
    with pytest.raises(CacheError, match="llm.cache must be one of"):
        AnswerCache(tmp_path, "sometimes")


def test_a_changed_rule_misses_the_embedded_reasoners_cache(tmp_path, dinner_left):
    # The rules reasoner reads the domain's rules from params, which the messages do not carry: a
    # stale answer laid out a cup by the old rules after a cup rule was added (dvc.lock of a34f269
    # to ac77554 held such text-only layouts). A changed rule must miss; a changed size must not.
    from lvdiffusor.domains import Rule
    from lvdiffusor.llm import RulesBackend

    cup_rule = Rule(kind="side", object="cup", anchor="plate", side="dominant")
    without = dinner_left.model_copy(update={"rules": [r for r in dinner_left.rules if r != cup_rule]})
    assert len(without.rules) == len(dinner_left.rules) - 1
    resized = dinner_left.model_copy(update={"sizes": dinner_left.sizes.model_copy(update={"train": 7})})
    objects = [O("plate", 0.26, 0.26), O("fork", 0.03, 0.18), O("knife", 0.02, 0.21), O("cup", 0.11, 0.08)]

    def ask(domain):
        r = Refiner(RulesBackend([domain], temperature=0.7, seed=0), domain, cache_root=tmp_path)
        out = r.layout_from_objects("t0", objects)
        return r.caches["layout"], out.scene

    cache, old = ask(without)
    assert cache.misses == 1
    cache, new = ask(dinner_left)
    assert cache.misses == 1 and cache.hits == 0  # asked afresh under the new rule
    cache, again = ask(resized)
    assert cache.hits == 1 and again.positions().tolist() == new.positions().tolist()
