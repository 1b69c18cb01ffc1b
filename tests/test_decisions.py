"""The decisions record (conf/decisions.yaml): docs/decisions.md is its rendering, every params key
it names exists, the decisions made on test data are marked as such, and the report's sentence on
tuning is generated from it and names them."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from lvdiffusor.config import compose, to_dict
from lvdiffusor.paths import decisions_doc, decisions_record
from lvdiffusor.reporting import report
from lvdiffusor.reporting.decisions import (
    TEST_SPLITS,
    DecisionsError,
    load_decisions,
    parse_decisions,
    render_markdown,
    tuning_sentence,
)

ROOT = Path(__file__).resolve().parents[1]
# The three decisions issue 29 names as made on test data (5580172, bcc90cc, 7d2d14b and 38ebc3f).
ON_TEST_DATA = {"cup_rule", "dinner_lefthanded_data_size", "execution_planner_fixes"}
_MISSING = object()


@pytest.fixture(scope="module")
def decisions():
    return load_decisions(decisions_record(ROOT))


def _lookup(params, key: str):
    node = params
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return _MISSING
        node = node[part]
    return node


def test_the_committed_doc_is_the_rendering_of_the_record(decisions):
    # After editing conf/decisions.yaml: python -m lvdiffusor.reporting.decisions
    assert decisions_doc(ROOT).read_text(encoding="utf-8") == render_markdown(decisions)


def test_every_key_of_the_record_is_in_the_composed_config(decisions):
    params = to_dict(compose())
    missing = [(d.id, key) for d in decisions for key in d.keys if _lookup(params, key) is _MISSING]
    assert not missing
    assert sum(len(d.keys) for d in decisions) >= 20


def test_the_key_lookup_can_fail():
    params = to_dict(compose())
    assert _lookup(params, "sampler.temperature") == pytest.approx(0.8)
    assert _lookup(params, "sampler.temperatur") is _MISSING
    assert _lookup(params, "sampler.temperature.value") is _MISSING


def test_the_decisions_made_on_test_data_are_marked_with_a_proposal(decisions):
    tested = {d.id: d for d in decisions if d.chosen_on in TEST_SPLITS}
    assert set(tested) == ON_TEST_DATA
    assert all(d.status != "kept" and (d.proposal or d.status == "redone" and d.justification) for d in tested.values())
    redo = tested["dinner_lefthanded_data_size"]  # re-chosen on the val split and benchmarks/val (issue 29)
    assert redo.status == "redone" and "benchmarks/val" in redo.command and "re-chosen on val" in redo.justification
    assert tested["cup_rule"].status == "redone" and "Emily Post" in tested["cup_rule"].justification


def test_the_unit_tests_a_proposal_names_exist(decisions):
    named = [m for d in decisions for m in re.findall(r"(tests/\w+\.py)?::(\w+)", d.proposal + d.justification)]
    assert len(named) == 3
    for path, name in named:
        assert path in ("", "tests/test_sim.py")
        assert f"def {name}(" in (ROOT / "tests" / "test_sim.py").read_text()


def test_the_report_sentence_names_every_decision_on_test_data(decisions):
    text = tuning_sentence(decisions)
    assert f"{len(decisions)} choices of defaults" in text and "docs/decisions.md" in text
    for name in ON_TEST_DATA:
        assert name in text
    assert "Kept as chosen on test data" not in text


def _record(**planted) -> dict:
    doc = yaml.safe_load(decisions_record(ROOT).read_text(encoding="utf-8"))
    base = dict(doc["decisions"][0])
    base.update(planted)
    doc["decisions"].append(base)
    return doc


def test_a_planted_decision_kept_on_a_test_split_is_named_in_the_sentence():
    planted = parse_decisions(_record(id="planted_weight", chosen_on="benchmark", status="kept",
                                      justification="it scored best on the benchmark"), "planted")
    text = tuning_sentence(planted)
    assert "planted_weight (benchmark, kept)" in text
    assert "Kept as chosen on test data: planted_weight." in text
    assert "4 were chosen on test data" in text


def test_the_report_generates_its_sentence_from_the_record():
    source = Path(report.__file__).read_text(encoding="utf-8")
    assert "nothing was tuned to a test set" not in source and "tuning_sentence()" in source


@pytest.mark.parametrize("planted, message", [
    ({"chosen_on": "test"}, "chosen_on 'test' is not one of"),
    ({"status": "maybe"}, "status 'maybe' is not one of"),
    ({"justification": ""}, "a kept decision needs its justification"),
    ({"chosen_on": "pipeline_test", "status": "undone"}, "needs a proposal"),
    ({"keys": "model.sigma_max"}, "keys must be a list"),
    ({"owner": "me"}, "unknown ['owner']"),
])
def test_a_bad_entry_is_one_error_naming_the_decision(planted, message):
    with pytest.raises(DecisionsError) as err:
        parse_decisions(_record(**{"id": "bad_one", **planted}), "conf/decisions.yaml")
    assert "conf/decisions.yaml: decision bad_one: " in str(err.value) and message in str(err.value)
