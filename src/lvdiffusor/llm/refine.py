"""The per-scene drivers the stages use: refine one detected scene, or lay out an object list
with no image (the w/o-VLM ablation). Each scene is one fresh exchange with the backend,
never a conversation that grows across scenes.

An exchange: look the request up in the cache; otherwise ask, validate, and re-ask with the
validation error at most `max_reasks` times; store only a validated answer. A scene whose
answers all fail, or that the backend rejects, comes back as a rejection with its reason.
Every request and answer is kept as a transcript record (the API key is never part of one).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from lvdiffusor.domains import Domain
from lvdiffusor.llm.backend import ChatBackend, LlmConfigError, public_url
from lvdiffusor.llm.cache import AnswerCache, CacheError, request_key
from lvdiffusor.llm.examples import Example
from lvdiffusor.llm.protocol import (
    AnswerError,
    LayoutAnswer,
    Task,
    answer_schema,
    build_messages,
    read_request,
    reask_message,
    validate_answer,
)
from lvdiffusor.names import LAYOUT, REFINE
from lvdiffusor.scene import Scene, SceneObject


@dataclass
class Outcome:
    """What one scene's exchange gave: a layout, or a rejection with its reason."""

    scene_id: str
    scene: Scene | None
    reason: str | None = None
    removed: list[dict[str, Any]] = field(default_factory=list)
    moved: dict[str, dict[str, Any]] = field(default_factory=dict)
    reasks: int = 0
    cache_hit: bool = False
    transcript: list[dict[str, Any]] = field(default_factory=list)

    @property
    def accepted(self) -> bool:
        return self.scene is not None

    def displacement(self) -> list[float]:
        """Returns how far (m) each kept object moved from its detected position."""
        return [math.hypot(m["dx"], m["dy"]) for m in self.moved.values()]


class Refiner:
    """Refines scenes through a chat backend, for one domain."""

    def __init__(
        self,
        backend: ChatBackend,
        domain: Domain,
        example: Example | None = None,
        cache_root: Path | None = None,
        cache_mode: str = "replay_or_call",
        max_reasks: int = 2,
        workers: int = 1,
    ):
        self.backend = backend
        # The processes lvdiffusor.llm.batch answers a stage's scenes in (0: one per core; 1: here).
        self.workers = int(workers)
        self.domain = domain
        self.example = example
        if int(max_reasks) < 0:
            raise LlmConfigError(f"llm.max_reasks must be 0 or more, got {max_reasks}")
        self.max_reasks = int(max_reasks)
        root = Path(cache_root) if cache_root is not None else None
        self.caches = {
            REFINE: AnswerCache(root / REFINE if root else None, cache_mode),
            LAYOUT: AnswerCache(root / "text_only" if root else None, cache_mode),
        }
        self.schema = answer_schema()
        # The in-context example of each task, rendered once: every scene's exchange starts with it.
        self._pairs = {t: example.pair(t, domain) if example is not None else None for t in (REFINE, LAYOUT)}

    def refine(self, scene: Scene) -> Outcome:
        """Returns the refined scene (detected sizes, new positions) or the rejection."""
        outcome, answer = self._exchange(REFINE, scene.id, scene.objects)
        if answer is None:
            return outcome
        kept = []
        for n, o in enumerate(answer.objects):
            src = scene.objects[o.id]
            kept.append(SceneObject(src.category, src.width, src.height, o.x, o.y, src.confidence, o.yaw))
            outcome.moved[str(n)] = {"from": o.id, "dx": round(o.x - src.x, 4), "dy": round(o.y - src.y, 4),
                                     "dyaw_deg": round(math.degrees(math.remainder(o.yaw - src.yaw, 2 * math.pi)), 1)}
        outcome.removed = [
            {"id": r.id, "category": scene.objects[r.id].category, "reason": r.reason} for r in answer.removed
        ]
        meta = dict(scene.meta)
        meta.update(
            llm=self.backend.label,
            removed=json.dumps(outcome.removed, separators=(",", ":")),
            moved=json.dumps(outcome.moved, separators=(",", ":")),
        )
        outcome.scene = Scene(scene.id, kept, meta)
        return outcome

    def layout_from_objects(self, scene_id: str, objects: Sequence[SceneObject], meta: dict | None = None) -> Outcome:
        """Returns a layout of the objects (sizes as given, no positions asked) or the rejection."""
        outcome, answer = self._exchange(LAYOUT, scene_id, objects)
        if answer is None:
            return outcome
        placed = [objects[o.id].moved(o.x, o.y).turned(o.yaw) for o in answer.objects]
        outcome.scene = Scene(scene_id, placed, dict(meta or {}) | {"llm": self.backend.label})
        return outcome

    def _exchange(self, task: Task, scene_id: str, objects: Sequence[SceneObject]) -> tuple[Outcome, LayoutAnswer | None]:
        b = self.backend
        messages = build_messages(task, self.domain, objects, self._pairs[task])
        request = read_request(messages)
        key = request_key(
            {
                "base_url": b.base_url,
                "model": b.model,
                "messages": messages,
                "temperature": b.temperature,
                "seed": b.seed,
                "schema": self.schema,
            }
        )
        outcome = Outcome(scene_id, None)
        cache = self.caches[task]

        def record(conversation: list, text: str, error: str | None, attempt: int, source: str, seconds: float) -> None:
            outcome.transcript.append(
                {
                    "scene_id": scene_id,
                    "task": task,
                    "attempt": attempt,
                    "source": source,
                    "base_url": public_url(b.base_url),
                    "model": b.model,
                    "temperature": b.temperature,
                    "seed": b.seed,
                    "cache_key": key,
                    "messages": list(conversation),
                    "answer": text,
                    "error": error,
                    "seconds": round(seconds, 4),
                }
            )

        cached = cache.get(key, what=f"scene {scene_id}")
        if cached is not None:
            outcome.cache_hit = True
            text = json.dumps(cached, separators=(",", ":"))
            # A cached answer passed these checks when stored; check again, trust nothing.
            try:
                answer = validate_answer(text, request, self.domain)
            except AnswerError as err:
                raise CacheError(f"{cache.path(key)}: the cached answer is invalid ({err}); delete it to ask again") from None
            record(messages, text, None, 0, "cache", 0.0)
            return self._settle(outcome, answer)

        conversation = list(messages)
        error = "no answer"
        for attempt in range(self.max_reasks + 1):
            t0 = time.perf_counter()
            text = ""
            try:
                text = b.complete(conversation, self.schema)
                answer = validate_answer(text, request, self.domain)
            except AnswerError as err:
                error = str(err)
                record(conversation, text, error, attempt, "backend", time.perf_counter() - t0)
                conversation = conversation + [
                    {"role": "assistant", "content": text},
                    {"role": "user", "content": reask_message(error)},
                ]
                continue
            record(conversation, text, None, attempt, "backend", time.perf_counter() - t0)
            outcome.reasks = attempt
            cache.put(key, answer.model_dump(mode="json"), b.model, public_url(b.base_url))
            return self._settle(outcome, answer)
        outcome.reasks = self.max_reasks
        outcome.reason = f"invalid answer after {self.max_reasks} re-asks: {error}"
        return outcome, None

    @staticmethod
    def _settle(outcome: Outcome, answer: LayoutAnswer) -> tuple[Outcome, LayoutAnswer | None]:
        if answer.rejection is not None:
            outcome.reason = answer.rejection
            outcome.removed = [{"id": r.id, "reason": r.reason} for r in answer.removed]
            return outcome, None
        return outcome, answer


def dump_transcript(records: Sequence[dict[str, Any]]) -> str:
    """Returns the records as JSON Lines."""
    return "".join(json.dumps(r, separators=(",", ":"), ensure_ascii=False, allow_nan=False) + "\n" for r in records)

