"""The containers-first execution order (Algorithm 1, step 2), asked of the LLM backend."""

from __future__ import annotations

import json

import pytest

from lvdiffusor.llm import AnswerError, RulesBackend, ask_order, containers_first
from lvdiffusor.llm.ordering import validate_order
from lvdiffusor.llm.server import serve


class Scripted:
    label = "scripted"
    base_url = "test://scripted"
    model = "scripted-1"
    temperature = 0.0
    seed = 0

    def __init__(self, answers):
        self.answers = list(answers)
        self.calls = 0

    def complete(self, messages, schema):
        self.calls += 1
        return self.answers.pop(0) if len(self.answers) > 1 else self.answers[0]


def test_the_rules_backend_puts_containers_and_supports_first(dinner):
    order = ask_order(RulesBackend([dinner]), dinner, ["cup", "fork", "saucer", "plate", "knife"])
    assert order.order == [2, 3, 0, 1, 4] and order.source == "rules"
    assert order.reason == "containers first: plate, saucer"


def test_it_agrees_with_the_simulators_rule(domains):
    from lvdiffusor.sim.planner import reorder_containers_first

    for domain in domains.values():
        cats = list(reversed(domain.categories))
        assert containers_first(domain, cats) == reorder_containers_first(cats, domain)


def test_the_backend_can_override_the_rule(dinner):
    answer = json.dumps({"order": [1, 0], "reason": "the fork first, to test"})
    assert ask_order(Scripted([answer]), dinner, ["plate", "fork"]).order == [1, 0]


def test_a_bad_order_is_reasked_then_replaced_by_the_domain_rule(dinner):
    backend = Scripted([json.dumps({"order": [0, 0], "reason": "x"})])
    order = ask_order(backend, dinner, ["fork", "plate"], max_reasks=2)
    assert backend.calls == 3
    assert order.order == [1, 0] and order.source == "domain rule" and "exactly once" in order.reason
    good = json.dumps({"order": [1, 0], "reason": "plate first"})
    assert ask_order(Scripted(["not json", good]), dinner, ["fork", "plate"]).source == "scripted"
    with pytest.raises(AnswerError, match="schema"):
        validate_order('{"order": [0]}', 1)


def test_the_served_reasoner_answers_the_ordering_question(office, monkeypatch):
    from lvdiffusor.llm import make_backend

    srv = serve([office], port=0)
    try:
        backend = make_backend({"name": "openai", "base_url": srv.base_url, "model": "lvd-rules",
                                "api_key_env": None, "max_retries": 0, "timeout": 10.0}, [office])
        order = ask_order(backend, office, ["mouse", "keyboard", "mug"])
        assert order.order == [0, 1, 2] and order.source == "openai:lvd-rules"  # the office has no containers
    finally:
        srv.shutdown()
        srv.server_close()
