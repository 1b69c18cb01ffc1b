"""The embedded rule-based reasoner: answers the two-phase protocol in the same JSON an LLM
would, reading only the request's messages (the items block of the last user message).

Phase 1 renders the domain's functional rules as sentences for the user's handedness.
Phase 2 keeps the required objects at their counts and the optional ones up to their most
copies (highest confidence first, then the most central), a companion only beside the object
it comes with, drops the rest with a reason, and repositions the kept objects by optimisation
(`lvdiffusor.placement`), as close to their detected positions as the rules allow.

A scene that lacks a required object (no fork among the detections) is answered with a
rejection, "missing required object: fork": inventing an object would put a size and a
position into the dataset that no image showed.

A layout request (an object list, no image: the w/o-VLM ablation) is answered with the
canonical arrangement.

Orientation (the domain's `orientation_rules`): an object a rule covers is set to the rule's yaw
(square to the user, parallel to its anchor, its handle to the hand); one without a rule keeps
its detected yaw (a layout's lie at yaw 0). The placement then keeps apart the axis-aligned boxes
around the turned ones.

Asked at temperature > 0, like a chat model, its choices (the root's
place, gaps, offsets, the order within a column) are sampled from a generator seeded by the
backend's seed and the request, so an answer is reproducible and the cache key (which holds
both) keeps its meaning; temperature 0 gives the deterministic template. Refinement stays
deterministic: it stays as close to the detections as the rules allow.
"""

from __future__ import annotations

import hashlib
import json
import math
from typing import Any, Mapping, Sequence

import numpy as np

from lvdiffusor import geometry, placement
from lvdiffusor.domains import Domain
from lvdiffusor.llm.protocol import (
    DIGITS,
    SCENARIO_WORDS,
    KeptItem,
    LayoutAnswer,
    yaw_degrees,
    ProtocolError,
    RemovedItem,
    Request,
    dump_answer,
    read_request,
)
from lvdiffusor.names import LAYOUT, REFINE
from lvdiffusor.prompting import count_phrase
from lvdiffusor.scene import SceneObject

# Bumped when the reasoner's answers change, so cached answers of an older reasoner miss.
VERSION = "2"


def _a(noun: str) -> str:
    """Returns the noun with its indefinite article ("a plate", "an office desk")."""
    return f"{'an' if noun[:1].lower() in 'aeiou' else 'a'} {noun}"


def requirements_text(domain: Domain, present: Sequence[str] | None = None) -> str:
    """Returns the phase 1 requirements: the domain's rules as sentences for its user.

    `present` limits the relation sentences to the rules whose two objects are kept.
    """
    keep = set(present) if present is not None else set(domain.categories)
    hand = domain.handedness
    parts = [
        f"The {SCENARIO_WORDS[domain.scenario]} is for a {hand}-handed user.",
        "It needs " + ", ".join(count_phrase(n, c) for c, n in domain.required.items()) + "; it may add "
        + ", ".join(f"up to {count_phrase(s.max_count, c)}" for c, s in domain.optional.items())
        + f", at most {domain.max_objects} objects in all.",
    ]
    for c, partner in domain.companions.items():
        parts.append(f"{_a(c).capitalize()} comes with {_a(partner)}.")
    parts += [r.sentence(hand) for r in domain.rules if r.object in keep and r.anchor in keep]
    parts += [r.sentence(hand) for r in domain.orientation_rules
              if r.object in keep and (r.anchor is None or r.anchor in keep)]
    stack = [f"a {c} on its {s}" for c, s in domain.stacking.items()]
    parts.append(
        "No two objects overlap" + (f" except {', '.join(stack)}" if stack else "")
        + f"; every object lies wholly inside the {domain.workspace.width} m x {domain.workspace.height} m workspace; "
        "sizes stay as they are."
    )
    return " ".join(parts)


def _priority(item: Mapping[str, Any]) -> tuple[float, float]:
    # Highest confidence first, then the most central: the VLM's clearest, best-framed object.
    x, y = float(item.get("x", 0.0)), float(item.get("y", 0.0))
    return (-float(item.get("confidence", 1.0)), x * x + y * y)


def select_items(domain: Domain, items: Sequence[Mapping[str, Any]]) -> tuple[list[int], list[RemovedItem], str | None]:
    """Returns (kept ids, removed items with reasons, rejection or None) for phase 2."""
    scenario = SCENARIO_WORDS[domain.scenario]
    by_cat: dict[str, list[int]] = {}
    removed: list[RemovedItem] = []
    for k, it in enumerate(items):
        cat = str(it["category"])
        if cat not in domain.vocabulary:
            removed.append(RemovedItem(id=k, reason=f"{_a(cat)} is not part of {_a(scenario)}"))
        else:
            by_cat.setdefault(cat, []).append(k)
    for ids in by_cat.values():
        ids.sort(key=lambda k: _priority(items[k]))
    quota = dict(domain.required)
    quota.update({c: s.max_count for c, s in domain.optional.items()})
    missing = [c for c, n in domain.required.items() if len(by_cat.get(c, [])) < n]
    if missing:
        return [], removed, f"missing required object: {missing[0]}"
    kept: list[int] = []
    for cat, ids in by_cat.items():
        n = quota.get(cat, 0)
        if n == 0 and cat in domain.companions.values():
            # A companion (the saucer) is kept only as often as what it comes with (the cup).
            sources = [c for c, p in domain.companions.items() if p == cat]
            n = sum(min(len(by_cat.get(c, [])), quota.get(c, 0)) for c in sources)
            why_none = f"{_a(cat)} without {' or '.join(_a(c) for c in sources)} is not needed"
        else:
            why_none = f"{_a(cat)} is not needed on a functional {scenario}"
        kept += ids[:n]
        for k in ids[n:]:
            reason = f"redundant {cat}: {n} needed, kept the more confident one" if n else why_none
            removed.append(RemovedItem(id=k, reason=reason))
    if len(kept) > domain.max_objects:
        # Keep required ones first, then by priority; the rest exceed the object limit.
        kept.sort(key=lambda k: (str(items[k]["category"]) not in domain.required, _priority(items[k])))
        for k in kept[domain.max_objects :]:
            removed.append(RemovedItem(id=k, reason=f"over the limit of {domain.max_objects} objects"))
        kept = kept[: domain.max_objects]
    kept.sort()
    removed.sort(key=lambda r: r.id)
    return kept, removed, None


def orient(domain: Domain, categories: Sequence[str], yaws: Sequence[float]) -> np.ndarray:
    """Returns the yaw (radians) of each object: its orientation rule's yaw for an object that a
    rule covers (squared up whether or not it was within the rule's tolerance: a detected
    heading a few degrees off is the detector's noise as often as the photo's), else its
    detected yaw. Rules apply in their order, so a parallel_to rule reads its anchor's yaw after
    the anchor's own rule has set it; every instance against the first instance of the anchor,
    as functional.check_orientation reads it."""
    out = np.array(yaws, dtype=np.float64)
    first: dict[str, int] = {}
    for n, c in enumerate(categories):
        first.setdefault(c, n)
    for rule in domain.orientation_rules:
        anchor = None
        if rule.anchor is not None:
            if rule.anchor not in first:
                continue
            anchor = SceneObject(rule.anchor, 1.0, 1.0, yaw=float(out[first[rule.anchor]]))
        target = float(geometry.fold_yaw(rule.target_yaw(domain.handedness, anchor), domain.symmetry(rule.object)))
        for n, c in enumerate(categories):
            if c == rule.object:
                out[n] = target + 0.0
    return out


def sampling_rng(messages: Sequence[Mapping[str, Any]], seed: int) -> np.random.Generator:
    """Returns the generator of one request's sampled choices: seeded by `seed` and the
    request's text, so the same request gives the same answer (the cache key holds both) and
    two object lists give two independent draws."""
    text = json.dumps(list(messages), sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    digest = int.from_bytes(hashlib.sha256(text.encode("utf-8")).digest()[:8], "little")
    return np.random.default_rng([int(seed), digest])


class RulesReasoner:
    """Answers protocol requests for the domains it knows, matched by scenario and handedness."""

    def __init__(self, domains: Sequence[Domain]):
        self._domains = {(d.scenario, d.handedness): d for d in domains}
        if not self._domains:
            raise ValueError("the rules reasoner needs at least one domain")

    def domain_for(self, request: Request) -> Domain:
        """Returns the domain of the request's scenario and user handedness."""
        key = (request.scenario, request.handedness)
        if key not in self._domains:
            raise ProtocolError(f"the rules reasoner knows no domain for {key}; it has {sorted(self._domains)}")
        return self._domains[key]

    def answer(self, messages: Sequence[Mapping[str, Any]], temperature: float = 0.0, seed: int = 0) -> LayoutAnswer:
        """Returns the answer to the refine or layout request that the messages carry, asked at
        `temperature` with `seed` like a chat model (0, the default: the deterministic answer)."""
        request = read_request(messages)
        if request.task not in (REFINE, LAYOUT):
            raise ProtocolError(f"the rules reasoner answers refine and layout requests, not {request.task!r}")
        domain = self.domain_for(request)
        items = request.items
        if request.task == LAYOUT:
            kept, removed, rejection = list(range(len(items))), [], None
            unknown = [str(it["category"]) for it in items if str(it["category"]) not in domain.vocabulary]
            if unknown:
                rejection = f"unknown object: {unknown[0]}"
        else:
            kept, removed, rejection = select_items(domain, items)
        cats = [str(items[k]["category"]) for k in kept]
        requirements = requirements_text(domain, cats if rejection is None else None)
        if rejection is not None:
            return LayoutAnswer(requirements=requirements, objects=[], removed=removed, rejection=rejection)
        sizes = np.array([[float(items[k]["width"]), float(items[k]["height"])] for k in kept])
        given = [math.radians(float(items[k].get("yaw_deg", 0.0))) for k in kept]
        yaws = orient(domain, cats, given)
        # The placement keeps apart the axis-aligned boxes around the objects as turned (their own
        # boxes at yaw 0 or a half turn).
        footprints = geometry.footprints(sizes, yaws)
        if request.task == REFINE:
            detected = np.array([[float(items[k]["x"]), float(items[k]["y"])] for k in kept])
            xy, how = placement.place(domain, cats, footprints, detected)
        else:
            xy, how = placement.place(domain, cats, footprints, None, sampling_rng(messages, seed), temperature)
        if xy is None:
            return LayoutAnswer(requirements=requirements, objects=[], removed=removed, rejection=how)
        objects = [
            KeptItem(
                id=k,
                category=cats[n],
                width=float(items[k]["width"]),
                height=float(items[k]["height"]),
                x=round(float(xy[n, 0]), DIGITS),
                y=round(float(xy[n, 1]), DIGITS),
                yaw_deg=yaw_degrees(yaws[n]),
            )
            for n, k in enumerate(kept)
        ]
        return LayoutAnswer(requirements=requirements, objects=objects, removed=removed, rejection=None)

    def reply(self, messages: Sequence[Mapping[str, Any]], temperature: float = 0.0, seed: int = 0) -> str:
        """Returns the answer as the compact JSON text a chat model would send."""
        return dump_answer(self.answer(messages, temperature, seed))


# The fields of a domain that the reasoner's answers depend on.
_READ = {"name", "scenario", "handedness", "vocabulary", "workspace", "required", "optional", "companions",
         "max_objects", "rules", "orientation_rules", "stacking"}


def source_digest(domains: Sequence[Domain] = ()) -> str:
    """Returns a short SHA-256 of the reasoner's code and of the domains it answers for, so that
    a changed reasoner, or a changed rule, vocabulary or workspace, misses the cache.

    Everything the answers depend on beyond the request itself (which the cache key holds): the
    reasoner reads each domain's rules, vocabulary, counts and workspace from params, none of
    which the messages carry: the keys of _READ, which dvc.yaml declares for refine and
    imagine_text_only. A domain's sizes (how many scenes per split) change no answer.
    """
    from pathlib import Path

    from pydantic_core import to_jsonable_python

    from lvdiffusor import domains as domains_module
    from lvdiffusor import functional, prompting

    h = hashlib.sha256()
    for module in (placement, domains_module, functional, prompting, geometry):
        h.update(Path(module.__file__).read_bytes())
    h.update(Path(__file__).read_bytes())
    for d in sorted(domains, key=lambda d: d.name):
        fields = {f: to_jsonable_python(getattr(d, f)) for f in sorted(_READ)}
        h.update(json.dumps(fields, sort_keys=True).encode("utf-8"))
    return h.hexdigest()[:12]


class RulesBackend:
    """The embedded backend: the rules reasoner behind the same face as a chat model, asked at
    `temperature` with `seed` (the `llm` block's), as a chat model would be."""

    base_url = "embedded://rules"

    def __init__(self, domains: Sequence[Domain], *, temperature: float, seed: int):
        self._reasoner = RulesReasoner(domains)
        self.model = f"lvd-rules-{VERSION}-{source_digest(domains)}"
        self.label = "rules"
        self.temperature = float(temperature)
        self.seed = int(seed)

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any], domains: Sequence[Domain]) -> RulesBackend:
        """Returns the backend of a validated `rules` block (conf/llm/rules.yaml's `_target_`)."""
        from lvdiffusor.llm.config import load_llm_config

        cfg = load_llm_config(cfg)
        return cls(domains, temperature=cfg.temperature, seed=cfg.seed)

    def complete(self, messages: Sequence[Mapping[str, Any]], schema: Mapping[str, Any] | None) -> str:
        """Returns the reasoner's JSON answer (the schema is the one it always keeps)."""
        return self._reasoner.reply(messages, temperature=self.temperature, seed=self.seed)
