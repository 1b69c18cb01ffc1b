"""The LLM step: chain-of-thought refinement of detected scenes, and layouts from object lists.

Public faces:
- `make_llm(cfg, domain, cache_root=None, examples_dir=None)` -> `Refiner` (chosen by cfg["name"]:
  `rules`, the embedded reasoner, or `openai`, any OpenAI-compatible endpoint), with
  `refine(scene)` and `layout_from_objects(scene_id, objects)`, each returning an `Outcome`;
- `make_backend(cfg, domains)`, the backend alone (what `lvd llm serve` and the tests use);
- `load_llm_config(block)`: the validated `llm` block (`RulesConfig`, `OpenAIConfig`);
- the protocol: `build_messages`, `validate_answer`, `LayoutAnswer`, `AnswerError`;
- `RulesReasoner`, `AnswerCache`, `serve`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

from lvdiffusor.config import TARGET, instantiate, to_dict
from lvdiffusor.domains import Domain
from lvdiffusor.llm.backend import BackendError, ChatBackend, LlmConfigError
from lvdiffusor.llm.cache import AnswerCache, CacheError, request_key
from lvdiffusor.llm.config import CONFIGS, OpenAIConfig, RulesConfig, load_llm_config
from lvdiffusor.llm.examples import Example, ExampleError, load_example
from lvdiffusor.llm.protocol import AnswerError, LayoutAnswer, build_messages, validate_answer
from lvdiffusor.llm.refine import Outcome, Refiner, dump_transcript
from lvdiffusor.llm.rules import RulesBackend, RulesReasoner

BACKENDS = tuple(CONFIGS)


def make_backend(cfg: Mapping[str, Any], domains: Sequence[Domain]) -> ChatBackend:
    """Returns the backend that the `llm` block's `_target_` names (Hydra's instantiate), built as
    target(block, domains) (`rules` answers for `domains`); a bad value of the block raises
    LlmConfigError naming its key."""
    checked = load_llm_config(cfg).model_dump()  # the block's values, checked before anything is built
    return instantiate({**checked, TARGET: (to_dict(cfg) or {}).get(TARGET)}, "llm", LlmConfigError, list(domains))


def make_llm(
    cfg: Mapping[str, Any],
    domain: Domain,
    cache_root: Path | None = None,
    examples_dir: Path | None = None,
    backend: ChatBackend | None = None,
) -> Refiner:
    """Returns the Refiner for `domain` over the configured backend (or the one given)."""
    block, cfg = cfg, load_llm_config(cfg)
    example = load_example(Path(examples_dir), domain) if examples_dir is not None else None
    return Refiner(
        backend if backend is not None else make_backend(block, [domain]),
        domain,
        example=example,
        cache_root=cache_root,
        cache_mode=cfg.cache,
        max_reasks=cfg.max_reasks,
        # The embedded reasoner answers in parallel processes; an endpoint, or a backend given, one request at a time.
        workers=getattr(cfg, "workers", 1) if backend is None else 1,
    )


def serve(*args: Any, **kwargs: Any):
    """Returns a started server of the rules reasoner (see lvdiffusor.llm.server.serve)."""
    from lvdiffusor.llm.server import serve as _serve

    return _serve(*args, **kwargs)


__all__ = [
    "AnswerCache", "AnswerError", "BackendError", "CacheError", "ChatBackend", "Example", "ExampleError",
    "LayoutAnswer", "LlmConfigError", "OpenAIConfig", "Outcome", "Refiner", "RulesBackend", "RulesConfig", "RulesReasoner",
    "build_messages", "dump_transcript", "load_example", "load_llm_config", "make_backend", "make_llm", "request_key",
    "serve", "validate_answer",
]
