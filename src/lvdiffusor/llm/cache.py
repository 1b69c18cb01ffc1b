"""The LLM answer cache: content-addressed by the SHA-256 of the canonical request.

The request is the base URL, the model, the messages, the temperature, the seed and the answer
schema; the same request gives the same key on every machine. Only validated answers are
stored, one JSON file per key. The folder is a DVC output (persist: true), so a new clone can
replay the LLM step without calling an LLM.

Modes: `call` always asks the backend (and refreshes the entry), `replay` never does (a miss is
an error), `replay_or_call` asks only on a miss.

Each entry records the protocol version it was asked in (llm.protocol.PROTOCOL). A new version
changes the requests' text, so an older cache misses whole; a replay that misses says when the
folder holds entries of an older version (version 1: objects without yaw), which must be asked
again.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, Mapping

from lvdiffusor.errors import LvdError
from lvdiffusor.io import write_text
from lvdiffusor.llm.protocol import PROTOCOL

MODES = ("call", "replay", "replay_or_call")


class CacheError(LvdError, RuntimeError):
    """A replay missed, or a cache entry is unreadable; the message names the folder or file."""


def request_key(request: Mapping[str, Any]) -> str:
    """Returns the hex SHA-256 of the request's canonical JSON (sorted keys, no spaces)."""
    text = json.dumps(request, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


class AnswerCache:
    """Validated answers under `folder`, one `<key>.json` each; None folder: nothing is kept."""

    def __init__(self, folder: Path | None, mode: str = "replay_or_call"):
        if mode not in MODES:
            raise CacheError(f"llm.cache must be one of {MODES}, got {mode!r}")
        if folder is None and mode == "replay":
            raise CacheError("llm.cache=replay needs a cache folder")
        self.folder = Path(folder) if folder is not None else None
        self.mode = mode
        self.hits = 0
        self.misses = 0

    def path(self, key: str) -> Path:
        """Returns the file of `key`."""
        if self.folder is None:
            raise CacheError("this cache keeps nothing: it has no folder")
        return self.folder / f"{key}.json"

    def get(self, key: str, what: str = "request") -> dict[str, Any] | None:
        """Returns the stored answer of `key`, None when the backend must be asked.

        Raises CacheError on a miss in replay mode, naming `what` was missed.
        """
        if self.mode == "call" or self.folder is None:
            self.misses += 1
            return None
        path = self.path(key)
        if not path.exists():
            self.misses += 1
            if self.mode == "replay":
                older = self._older_protocol()
                raise CacheError(
                    f"{self.folder}: no cached answer for {what} (key {key[:12]}); llm.cache=replay never "
                    "calls the LLM: set llm.cache=replay_or_call to ask it"
                    + (f". The folder holds answers of protocol {older}, asked before protocol {PROTOCOL} "
                       "(objects with a yaw): their requests differ, so every one misses" if older else "")
                )
            return None
        try:
            entry = json.loads(path.read_text(encoding="utf-8"))
            answer = entry["answer"]
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise CacheError(f"{path}: unreadable cache entry ({err}); delete it to ask the LLM again") from None
        self.hits += 1
        return answer

    def _older_protocol(self, sample: int = 20) -> int | None:
        """Returns the protocol version of entries in the folder older than PROTOCOL (1 where an
        entry records none), looking at up to `sample` of them; None when they are current."""
        for path in sorted(self.folder.glob("*.json"))[:sample] if self.folder is not None else []:
            try:
                version = int(json.loads(path.read_text(encoding="utf-8")).get("protocol", 1))
            except (OSError, ValueError, TypeError, AttributeError):
                continue
            if version < PROTOCOL:
                return version
        return None

    def put(self, key: str, answer: Mapping[str, Any], model: str, base_url: str) -> None:
        """Stores a validated answer under `key` (atomically)."""
        if self.folder is None:
            return
        entry = {"key": key, "model": model, "base_url": base_url, "protocol": PROTOCOL, "answer": dict(answer)}
        write_text(self.path(key), json.dumps(entry, sort_keys=True, allow_nan=False) + "\n")
