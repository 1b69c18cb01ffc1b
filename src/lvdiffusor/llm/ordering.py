"""The execution order question (paper, Algorithm 1, step 2): containers before the things
that go on them. The rule comes from the domain config (`container: true` categories and the
supports of `stacking`); an LLM backend may override it by answering this question.

One exchange: the objects as JSON, the question, and a JSON answer {"order": [ids], "reason":
str} that must be a permutation of the ids. Bounded re-asks; if the backend never gives a valid
order, the domain's rule is used and the outcome says so.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from pydantic import BaseModel, ConfigDict, ValidationError

from lvdiffusor.domains import Domain
from lvdiffusor.llm.backend import ChatBackend
from lvdiffusor.llm.protocol import SCENARIO_WORDS, AnswerError, reask_message, strip_fences


class OrderAnswer(BaseModel):
    """The ids in the order the robot should place them, and why."""

    model_config = ConfigDict(extra="forbid")
    order: list[int]
    reason: str


def containers_first(domain: Domain, categories: Sequence[str]) -> list[int]:
    """Returns the domain's rule: containers (and supports) first, otherwise the given order."""
    bases = set(domain.containers) | set(domain.stacking.values())
    first = [i for i, c in enumerate(categories) if c in bases]
    return first + [i for i in range(len(categories)) if i not in first]


def order_messages(domain: Domain, categories: Sequence[str]) -> list[dict[str, str]]:
    """Returns the messages of the ordering question."""
    block = {
        "task": "order",
        "scenario": domain.scenario,
        "user": {"handedness": domain.handedness},
        "workspace": {"width": domain.workspace.width, "height": domain.workspace.height},
        "vocabulary": domain.categories,
        "items": [{"id": i, "category": c} for i, c in enumerate(categories)],
    }
    system = (
        f"A robot arm with a suction cup sets up a {SCENARIO_WORDS[domain.scenario]}, one object at a time. "
        "Containers and supports (a plate, a bowl, a saucer) must be placed before the objects that go on "
        'them. Answer with one JSON object and nothing else: {"order": [every id once, in placing order], '
        '"reason": "one sentence"}.'
    )
    user = (
        "In which order should these objects be placed?\n```json\n"
        + json.dumps(block, separators=(",", ":"))
        + "\n```\nAnswer with the JSON object only."
    )
    return [{"role": "system", "content": system}, {"role": "user", "content": user}]


def validate_order(text: str, n: int) -> OrderAnswer:
    """Returns the answer in `text` if it is a permutation of range(n); else AnswerError."""
    try:
        answer = OrderAnswer.model_validate(json.loads(strip_fences(text or "")))
    except json.JSONDecodeError as err:
        raise AnswerError(f"the answer is not valid JSON ({err.msg})") from None
    except ValidationError as err:
        raise AnswerError(f"the answer does not match the schema: {err.errors()[0]['msg']}") from None
    if sorted(answer.order) != list(range(n)):
        raise AnswerError(f"order {answer.order} must hold every id 0..{n - 1} exactly once")
    return answer


@dataclass(frozen=True)
class Order:
    """An execution order and where it came from (the backend's label, or "domain rule")."""

    order: list[int]
    source: str
    reason: str


def ask_order(backend: ChatBackend, domain: Domain, categories: Sequence[str], max_reasks: int = 2) -> Order:
    """Returns the backend's containers-first order, or the domain's rule if it never answers validly."""
    conversation: list[Mapping[str, Any]] = order_messages(domain, categories)
    schema = OrderAnswer.model_json_schema()
    error = ""
    for _ in range(max_reasks + 1):
        text = ""
        try:
            text = backend.complete(conversation, schema)
            answer = validate_order(text, len(categories))
            return Order(answer.order, backend.label, answer.reason)
        except AnswerError as err:
            error = str(err)
            conversation = [*conversation, {"role": "assistant", "content": text},
                            {"role": "user", "content": reask_message(error)}]
    return Order(containers_first(domain, categories), "domain rule", f"the backend gave no valid order: {error}")
