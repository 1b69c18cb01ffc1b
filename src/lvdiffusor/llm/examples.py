"""The hand-written in-context examples (conf/llm/examples/<scenario>_<handedness>.yaml).

One per scenario and handedness: a detected scene with the usual VLM faults and the answer a
careful model would give. Each is checked against the protocol when loaded, so an example that
breaks the schema or the layout checks is named once instead of teaching a model the wrong
format. The text-only task uses the same example, restricted to its kept objects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import yaml

from lvdiffusor.domains import Domain
from lvdiffusor.errors import LvdError
from lvdiffusor.llm.protocol import (
    AnswerError,
    LayoutAnswer,
    Task,
    check_layout,
    dump_answer,
    items_block,
    read_request,
    user_message,
)
from lvdiffusor.names import LAYOUT, REFINE
from lvdiffusor.scene import SceneObject


class ExampleError(LvdError, ValueError):
    """An in-context example file is missing or does not keep the protocol."""


@dataclass(frozen=True)
class Example:
    """A detected scene and the answer to it."""

    path: Path
    items: list[SceneObject]
    answer: LayoutAnswer

    def pair(self, task: Task, domain: Domain) -> tuple[str, str]:
        """Returns (user message, assistant answer) of this example for the task."""
        if task == REFINE:
            return user_message(items_block(REFINE, domain, self.items)), dump_answer(self.answer)
        kept = [self.items[o.id] for o in self.answer.objects]
        objects = [o.model_copy(update={"id": n}) for n, o in enumerate(self.answer.objects)]
        answer = LayoutAnswer(requirements=self.answer.requirements, objects=objects, removed=[], rejection=None)
        return user_message(items_block(LAYOUT, domain, kept)), dump_answer(answer)


def example_path(folder: Path, domain: Domain) -> Path:
    return Path(folder) / f"{domain.scenario}_{domain.handedness}.yaml"


def load_example(folder: Path, domain: Domain) -> Example:
    """Returns the example for the domain's scenario and handedness, checked."""
    path = example_path(folder, domain)
    if not path.exists():
        raise ExampleError(f"{path}: no in-context example for {domain.scenario}, {domain.handedness}-handed")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
        items = [
            SceneObject(str(it["category"]), float(it["width"]), float(it["height"]), float(it["x"]), float(it["y"]),
                        float(it.get("confidence", 1.0)), math.radians(float(it.get("yaw_deg", 0.0))))
            for it in data["items"]
        ]
        answer = LayoutAnswer.model_validate(data["answer"])
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as err:
        raise ExampleError(f"{path}: {err}") from None
    for key in ("scenario", "handedness"):
        if data.get(key) != getattr(domain, key):
            raise ExampleError(f"{path}: {key} is {data.get(key)!r}, expected {getattr(domain, key)!r}")
    request = read_request([{"role": "user", "content": user_message(items_block(REFINE, domain, items))}])
    try:
        check_layout(answer, request, domain)
    except AnswerError as err:
        raise ExampleError(f"{path}: the answer breaks the protocol: {err}") from None
    return Example(path, items, answer)
