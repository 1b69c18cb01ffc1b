"""The face every LLM backend shows the refinement driver: one chat exchange, answered as text."""

from __future__ import annotations

from typing import Any, Mapping, Protocol, Sequence
from urllib.parse import urlsplit, urlunsplit

from lvdiffusor.errors import LvdError


class BackendError(LvdError, RuntimeError):
    """The backend cannot be reached or refuses the request: the run stops, naming the endpoint."""


class LlmConfigError(LvdError, ValueError):
    """The `llm` block of params.yaml is invalid (an unknown backend, a missing key variable)."""


class ChatBackend(Protocol):
    """A chat model: `complete` returns the assistant's text for the messages."""

    label: str  # written to the tables' `llm` column
    base_url: str  # part of the cache key: the same model elsewhere is another model
    model: str
    temperature: float
    seed: int

    def complete(self, messages: Sequence[Mapping[str, Any]], schema: Mapping[str, Any] | None) -> str: ...


def public_url(url: str) -> str:
    """Returns the URL without any user:password part, for logs and transcripts."""
    parts = urlsplit(url)
    if parts.username or parts.password:
        host = parts.hostname or ""
        if parts.port:
            host = f"{host}:{parts.port}"
        return urlunsplit((parts.scheme, host, parts.path, parts.query, parts.fragment))
    return url
