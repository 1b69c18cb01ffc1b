"""The `openai` backend: any OpenAI-compatible chat endpoint (OpenAI, vLLM, Ollama,
llama.cpp, `lvd llm serve`) through the openai SDK.

The base URL, the model, the timeout, the retries and the NAME of the environment variable that
holds the key come from config (conf/llm/openai.yaml); the key itself is read from the
environment and never stored, logged or cached. A URL with credentials is refused by the `llm`
block's check (lvdiffusor.llm.config), and every URL is redacted from each log line, message and
record all the same.
Temperature 0 and a fixed seed make answers as repeatable as the server allows. The answer
schema travels as `response_format` (structured outputs) where the server accepts it; a server
that answers such a request with HTTP 400 or 422 is asked again in plain text, for the rest of the run
(the answer is validated either way).

`llm.timeout` bounds the whole answer of one request (connecting, sending, the headers and the
body), not each read: every socket operation gets at most the time left (`_Deadline`), so a
server that trickles a byte a second cannot hold a run. The body is read as data and checked
(`completion_text`): a body that is no chat completion (not JSON, nested 100,000 deep, a list,
choices of strings, content that is no text) is an invalid answer, re-asked like any other.
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
from typing import Any, Mapping, Sequence
from urllib.parse import urlsplit

from lvdiffusor.llm.backend import BackendError, LlmConfigError
from lvdiffusor.llm.protocol import AnswerError
from lvdiffusor.redact import install_log_redaction, redact_url

log = logging.getLogger(__name__)
_LOCAL_HOSTS = {"localhost", "127.0.0.1", "::1", "0.0.0.0"}
# Local servers need no key, but the SDK insists on a non-empty one.
_NO_KEY = "no-key-needed"
# Keys without a default here: conf/llm/openai.yaml is their one home.
REQUIRED = ("base_url", "model", "timeout", "max_retries")


def _is_local(url: str) -> bool:
    return (urlsplit(url).hostname or "") in _LOCAL_HOSTS


def resolve_key(cfg: Mapping[str, Any]) -> str:
    """Returns the API key from the environment variable that `cfg.api_key_env` names."""
    env = cfg.get("api_key_env")
    key = os.environ.get(env) if env else None
    if key:
        return key
    if _is_local(str(cfg["base_url"])):
        return _NO_KEY
    if not env:
        raise LlmConfigError(f"llm.api_key_env is empty, and {redact_url(str(cfg['base_url']))} is not a local server")
    raise LlmConfigError(f"the environment variable {env} (llm.api_key_env) holding the API key is not set")


class _DeadlineStream:
    """A network stream whose every read and write ends by its request's deadline."""

    def __init__(self, stream: Any, deadline: _Deadline):
        self._stream, self._deadline = stream, deadline

    def read(self, max_bytes: int, timeout: float | None = None) -> bytes:
        return self._stream.read(max_bytes, self._deadline.left(timeout, "ReadTimeout"))

    def write(self, buffer: bytes, timeout: float | None = None) -> None:
        self._stream.write(buffer, self._deadline.left(timeout, "WriteTimeout"))

    def close(self) -> None:
        self._stream.close()

    def start_tls(self, ssl_context: Any, server_hostname: str | None = None, timeout: float | None = None) -> _DeadlineStream:
        return _DeadlineStream(self._stream.start_tls(ssl_context, server_hostname,
                                                      self._deadline.left(timeout, "ConnectTimeout")),
                               self._deadline)

    def get_extra_info(self, info: str) -> Any:
        return self._stream.get_extra_info(info)


class _Deadline:
    """httpcore's network backend, with a deadline per request: `start` (an httpx request hook,
    called before each attempt in the thread that makes it) sets it, and each socket operation
    of that thread gets at most the time left, so the timeout bounds the whole answer."""

    def __init__(self, seconds: float):
        import httpcore2

        self.seconds = seconds
        self._httpcore = httpcore2
        self._backend = httpcore2.SyncBackend()
        self._local = threading.local()

    def start(self, request: Any = None) -> None:
        self._local.until = time.monotonic() + self.seconds

    def left(self, timeout: float | None, error: str) -> float | None:
        until = getattr(self._local, "until", None)
        if until is None:
            return timeout
        left = until - time.monotonic()
        if left <= 0:
            raise getattr(self._httpcore, error)(f"no whole answer within {self.seconds:g} s")
        return left if timeout is None else min(timeout, left)

    def connect_tcp(self, host: str, port: int, timeout: float | None = None, local_address: str | None = None,
                    socket_options: Any = None) -> _DeadlineStream:
        stream = self._backend.connect_tcp(host, port, self.left(timeout, "ConnectTimeout"), local_address, socket_options)
        return _DeadlineStream(stream, self)

    def connect_unix_socket(self, path: str, timeout: float | None = None, socket_options: Any = None) -> _DeadlineStream:
        return _DeadlineStream(self._backend.connect_unix_socket(path, self.left(timeout, "ConnectTimeout"), socket_options),
                               self)

    def sleep(self, seconds: float) -> None:
        self._backend.sleep(seconds)


def _http_client(timeout: float) -> Any:
    """Returns the httpx client of the SDK, its requests bounded by `timeout` as a whole."""
    import httpx2

    deadline = _Deadline(timeout)
    transport = httpx2.HTTPTransport(limits=httpx2.Limits(max_connections=100, max_keepalive_connections=20))
    client = httpx2.Client(transport=transport, timeout=timeout, follow_redirects=True,
                           event_hooks={"request": [deadline.start]})
    # The proxies of the environment (HTTPS_PROXY) get transports of their own: bound them too.
    for t in (transport, *client._mounts.values()):
        pool = getattr(t, "_pool", None)
        if pool is not None:
            if not hasattr(pool, "_network_backend"):
                raise RuntimeError("httpcore2's ConnectionPool has no _network_backend: llm.timeout cannot be bounded")
            pool._network_backend = deadline
    return client


def _kind(value: Any) -> str:
    """Returns the JSON name of a parsed value's type."""
    if isinstance(value, bool):
        return "boolean"
    return {dict: "object", list: "array", str: "string", int: "number", float: "number"}.get(type(value), "null")


def completion_text(body: bytes) -> str:
    """Returns the assistant's text of a chat completion's body, or raises AnswerError saying in
    one line how the body is no chat completion (it is data from outside: nothing is assumed)."""
    where = "the response is not a chat completion"
    try:
        data = json.loads(body)
    except RecursionError:
        raise AnswerError(f"{where}: its JSON is nested too deeply") from None
    except ValueError as err:  # not JSON, not UTF-8, an integer of thousands of digits
        raise AnswerError(f"{where}: not valid JSON ({' '.join(str(err).split())[:120]})") from None
    if not isinstance(data, dict):
        raise AnswerError(f"{where}: a JSON {_kind(data)}, not an object")
    choices = data.get("choices")
    if not isinstance(choices, list) or not choices:
        raise AnswerError("the response has no choices")
    message = choices[0].get("message") if isinstance(choices[0], dict) else None
    if not isinstance(message, dict):
        raise AnswerError(f"{where}: choices[0] holds no message object")
    refusal = message.get("refusal")
    if refusal:
        text = " ".join(refusal.split())[:300] if isinstance(refusal, str) else f"a JSON {_kind(refusal)}"
        raise AnswerError(f"the model refused: {text}")
    content = message.get("content")
    if content is None:
        return ""
    if not isinstance(content, str):
        raise AnswerError(f"the answer (choices[0].message.content) must be text, got a JSON {_kind(content)}")
    return content


class OpenAIBackend:
    """A chat model behind an OpenAI-compatible /v1/chat/completions endpoint."""

    def __init__(self, cfg: Mapping[str, Any], domains: Any = None):
        """`cfg` is the `llm` block; `domains` is not used (the request names its domain), and is
        taken so that every backend of conf/llm is built as target(block, domains)."""
        import openai

        for field in REQUIRED:
            if cfg.get(field) is None or cfg.get(field) == "":
                raise LlmConfigError(f"llm.{field} is required for the openai backend")
        install_log_redaction()  # httpx logs every request's URL
        self._openai = openai
        self.base_url = str(cfg["base_url"])
        self.model = str(cfg["model"])
        self.temperature = float(cfg.get("temperature", 0.0))
        self.seed = int(cfg.get("seed", 0))
        self.label = f"openai:{self.model}"
        self._structured = bool(cfg.get("json_schema", True))
        self._client = openai.OpenAI(
            base_url=self.base_url,
            api_key=resolve_key(cfg),
            timeout=float(cfg["timeout"]),
            max_retries=int(cfg["max_retries"]),
            http_client=_http_client(float(cfg["timeout"])),
        )

    @property
    def structured(self) -> bool:
        """Returns whether requests still carry the schema as response_format."""
        return self._structured

    def complete(self, messages: Sequence[Mapping[str, Any]], schema: Mapping[str, Any] | None) -> str:
        """Returns the assistant's text; raises BackendError when the endpoint fails."""
        kwargs: dict[str, Any] = {
            "model": self.model,
            "messages": [dict(m) for m in messages],
            "temperature": self.temperature,
            "seed": self.seed,
        }
        if self._structured and schema is not None:
            fmt = {"type": "json_schema", "json_schema": {"name": "layout_answer", "schema": dict(schema), "strict": True}}
            try:
                return self._create(kwargs | {"response_format": fmt})
            except (self._openai.BadRequestError, self._openai.UnprocessableEntityError) as err:
                log.warning("%s refused response_format (%s); asking in plain text from now on",
                            redact_url(self.base_url), err.status_code)
                self._structured = False
        return self._create(kwargs)

    def _create(self, kwargs: dict[str, Any]) -> str:
        o = self._openai
        where = redact_url(self.base_url)
        try:
            response = self._client.chat.completions.with_raw_response.create(**kwargs)
        except (o.BadRequestError, o.UnprocessableEntityError) as err:
            if "response_format" in kwargs:
                raise  # the caller falls back to plain text
            raise BackendError(f"{where} rejected the request for model {self.model!r} (HTTP {err.status_code})") from None
        except (o.AuthenticationError, o.PermissionDeniedError) as err:
            raise BackendError(f"{where} refused the API key (HTTP {err.status_code})") from None
        except o.APITimeoutError:
            raise BackendError(f"{where} did not answer in time (llm.timeout)") from None
        except o.APIConnectionError:
            raise BackendError(f"{where} is not reachable") from None
        except o.NotFoundError as err:
            if err.code == "model_not_found" or err.param == "model":
                raise BackendError(f"{where} does not serve the model {self.model!r} (HTTP 404 model_not_found): "
                                   "check llm.model") from None
            raise BackendError(f"{where} answered HTTP 404 for model {self.model!r}: check llm.model, and that "
                               "llm.base_url ends where the API does (e.g. /v1)") from None
        except o.APIStatusError as err:
            raise BackendError(f"{where} answered HTTP {err.status_code} for model {self.model!r}") from None
        except o.OpenAIError as err:  # any other failure of the SDK's: still one line
            raise BackendError(f"{where} failed: {type(err).__name__}") from None
        return completion_text(response.http_response.content)
