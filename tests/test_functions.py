"""Functions as conditions (issue 32): parts, their tokens, and one vocabulary for every domain."""

from __future__ import annotations

import pytest

from lvdiffusor.functions import FUNCTION_PARTS, Function, FunctionError, FunctionTokens, JointVocabulary
from lvdiffusor.scene import Scene, SceneObject


def test_each_domain_is_for_its_scenario_and_its_users_hand(domains):
    got = {name: Function.of_domain(d) for name, d in domains.items()}
    assert got["office_lefthanded"]["scenario"] == "office" and got["office_lefthanded"]["hand"] == "left"
    assert got["dinner_vanilla"].label() == "dinner, right hand"
    assert len(set(got.values())) == len(domains)  # four domains, four functions


@pytest.mark.parametrize("values, match", [
    ({"scenario": "office"}, "the part 'hand' is missing"),
    ({"scenario": "office", "hand": "both"}, "hand both is not one of"),
    ({"scenario": "kitchen", "hand": "left"}, "scenario kitchen is not one of"),
    ({"scenario": "office", "hand": "left", "guests": "two"}, r"unknown part\(s\) \['guests'\]"),
])
def test_a_function_names_every_part_with_one_of_its_values(values, match):
    with pytest.raises(FunctionError, match=match):
        Function.of(values)


def test_each_function_is_one_row_per_part_and_a_further_part_is_more_rows(domains):
    tokens = FunctionTokens(FUNCTION_PARTS)
    rows = {name: tuple(tokens.of(Function.of_domain(d))) for name, d in domains.items()}
    assert tokens.size == sum(len(v) for v in FUNCTION_PARTS.values())
    assert len(set(rows.values())) == len(domains)
    # office and left-handed dinner share a row each with the left-handed desk: its parts, composed
    assert rows["office_lefthanded"] == (rows["office_vanilla"][0], rows["dinner_lefthanded"][1])
    wider = FunctionTokens({**FUNCTION_PARTS, "guests": ("one", "two")})
    assert wider.size == tokens.size + 2
    with pytest.raises(FunctionError, match="are not the table's"):
        wider.of(Function.of_domain(domains["office_vanilla"]))
    narrow = FunctionTokens({"scenario": ("dinner",), "hand": ("right", "left")})
    with pytest.raises(FunctionError, match="the table has no row for scenario office"):
        narrow.of(Function.of_domain(domains["office_vanilla"]))


def test_the_joint_vocabulary_holds_every_category_and_refuses_a_plate_on_a_desk(domains):
    vocab = JointVocabulary.of(domains.values())
    assert set(vocab.categories) == {c for d in domains.values() for c in d.vocabulary}
    assert list(vocab.categories) == sorted(vocab.categories)
    assert {"plate", "fork"} <= vocab.of_scenario["dinner"] and "plate" not in vocab.of_scenario["office"]
    desk = Function.of_domain(domains["office_lefthanded"])
    vocab.check(Scene("ok", [SceneObject("monitor", 0.55, 0.2), SceneObject("mouse", 0.06, 0.11)]), desk)
    with pytest.raises(FunctionError) as err:
        vocab.check(Scene("s1", [SceneObject("monitor", 0.55, 0.2), SceneObject("plate", 0.26, 0.26)]), desk)
    assert str(err.value) == ("scene s1: plate is not of the office scenario, so the scene cannot be drawn under "
                              "the function office, left hand")
    only_dinner = JointVocabulary.of([domains["dinner_vanilla"]])
    with pytest.raises(FunctionError, match="no domain of the office scenario"):
        only_dinner.check(Scene("s2", [SceneObject("monitor", 0.55, 0.2)]), desk)


def test_two_domains_that_disagree_on_a_category_have_no_joint_vocabulary(domains):
    office = domains["office_vanilla"]
    spec = office.vocabulary["mug"].model_copy(update={"width": (0.3, 0.4)})
    odd = office.model_copy(update={"name": "odd", "vocabulary": {**office.vocabulary, "mug": spec}})
    with pytest.raises(FunctionError, match="category 'mug': domain odd gives it"):
        JointVocabulary.of([office, odd])
    with pytest.raises(FunctionError, match="at least one domain"):
        JointVocabulary.of([])
