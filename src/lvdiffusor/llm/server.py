"""The rules reasoner served as an OpenAI-compatible chat endpoint (`lvd llm serve`).

POST /v1/chat/completions answers the protocol's messages with the reasoner's JSON, in the
shape of an OpenAI chat completion; GET /v1/models lists the one model, and a request naming
another model is answered 404 `model_not_found`, as OpenAI does (a mistyped `llm.model` shows). It is meant for
localhost: it lets the `openai` backend, and any tool that speaks the OpenAI API, be tested
end to end without a model. The standard library's ThreadingHTTPServer is all it needs.
"""

from __future__ import annotations

import json
import re
import sys
import threading
import time
import uuid
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any, Sequence
from urllib.parse import unquote, urlsplit

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from lvdiffusor.domains import Domain
from lvdiffusor.llm.protocol import ProtocolError
from lvdiffusor.llm.rules import RulesReasoner

MODEL = "lvd-rules"
MAX_BODY = 4 * 1024 * 1024
# The protocol's exchange is a handful of messages (system, example pair, request, re-asks);
# validating 100,000 of them would take a second.
MAX_MESSAGES = 256
# Seconds a connection may stay silent (a half-open one, an idle keep-alive) before it is
# closed, so that such connections cannot pin the server's threads.
TIMEOUT = 15.0
LOCAL_HOSTS = frozenset({"localhost", "127.0.0.1", "::1"})
_DIGITS = re.compile(r"[0-9]+")


class _ChatMessage(BaseModel):
    model_config = ConfigDict(extra="allow")
    role: str
    content: str | list[Any] | None = None


_MODEL_CARD = {"id": MODEL, "object": "model", "created": 0, "owned_by": "lvdiffusor"}


class _ChatRequest(BaseModel):
    model_config = ConfigDict(extra="allow")
    messages: list[_ChatMessage] = Field(min_length=1)
    model: str | None = None  # absent: the one model; another name: 404 as OpenAI answers
    response_format: Any = None


class ReasonerServer(ThreadingHTTPServer):
    """An HTTP server that answers chat completions with the rules reasoner.

    Only for this machine: a request must name a local host (or the bound address) in `Host`,
    come from no foreign web page (`Origin`), and carry JSON, so that a page open in a browser
    can neither post to it directly nor through DNS rebinding.
    """

    daemon_threads = True
    # socketserver's default backlog of 5 makes the sixth of a burst of clients wait for a SYN
    # retry (a second or more); parallel refine workers and a flood of idle sockets are bursts.
    request_queue_size = 128

    def __init__(self, address: tuple[str, int], domains: Sequence[Domain], accept_response_format: bool = True,
                 timeout: float = TIMEOUT):
        self.reasoner = RulesReasoner(domains)
        # False mimics servers that refuse structured outputs with HTTP 400 (to test the fallback).
        self.accept_response_format = accept_response_format
        self.request_timeout = timeout
        self.allowed_hosts = LOCAL_HOSTS | ({address[0]} - {"", "0.0.0.0", "::"})
        super().__init__(address, _Handler)

    @property
    def base_url(self) -> str:
        host, port = self.server_address[:2]
        return f"http://{host}:{port}/v1"

    def handle_error(self, request: Any, client_address: Any) -> None:
        """Says in one line what broke a connection (a client gone mid-answer is no news)."""
        err = sys.exc_info()[1]
        if not isinstance(err, (ConnectionError, TimeoutError)):
            print(f"lvd llm serve: error on a connection from {client_address[0]}: {type(err).__name__}: {err}",
                  file=sys.stderr)


def _hostname(value: str) -> str | None:
    """Returns the host of a Host header or an Origin URL, lower-case (None if unreadable)."""
    try:
        return urlsplit(value if "//" in value else f"//{value}").hostname
    except ValueError:
        return None


class _Handler(BaseHTTPRequestHandler):
    server: ReasonerServer
    protocol_version = "HTTP/1.1"
    # Headers and body leave in one segment: otherwise Nagle and delayed ACKs add ~40 ms a request.
    disable_nagle_algorithm = True
    wbufsize = -1

    def setup(self) -> None:
        self.timeout = self.server.request_timeout  # the socket's timeout, set by StreamRequestHandler
        super().setup()

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - the stdlib's name
        pass  # requests carry no secrets, but one line per scene is noise

    def _send(self, status: int, body: dict[str, Any], close: bool = False) -> None:
        data = json.dumps(body).encode("utf-8")
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        if close:
            # The body was not read: what is left of it must not be taken for the next request.
            self.send_header("Connection", "close")
            self.close_connection = True
        self.end_headers()
        self.wfile.write(data)

    def _error(self, status: HTTPStatus, message: str, param: str | None = None, close: bool = False) -> None:
        error = {"message": message, "type": "invalid_request_error", "param": param, "code": None}
        self._send(status, {"error": error}, close)

    def _unknown_model(self, name: Any) -> None:
        """Answers as OpenAI does for a model it does not serve: 404, model_not_found."""
        shown = name if isinstance(name, str) else json.dumps(name)
        error = {"message": f"The model {shown[:100]!r} does not exist: this server serves {MODEL!r} only",
                 "type": "invalid_request_error", "param": "model", "code": "model_not_found"}
        self._send(HTTPStatus.NOT_FOUND, {"error": error})

    def _route(self) -> str:
        """Returns the request's path without the query or a trailing slash."""
        return urlsplit(self.path).path.rstrip("/")

    def _foreign(self) -> str | None:
        """Returns why the request may come from a web page rather than a local client (or None)."""
        host = self.headers.get("Host")
        if host is not None and _hostname(host) not in self.server.allowed_hosts:
            return f"host {host!r} is not served: this server answers localhost only"
        origin = self.headers.get("Origin")
        if origin is not None and _hostname(origin) not in self.server.allowed_hosts:
            return f"origin {origin!r} is refused: this server answers local clients only"
        return None

    def _body_length(self) -> int | tuple[HTTPStatus, str]:
        """Returns the declared body length, or the status and message that refuse it."""
        if self.headers.get("Transfer-Encoding"):
            return HTTPStatus.LENGTH_REQUIRED, "send the body with a Content-Length, not chunked"
        values = self.headers.get_all("Content-Length") or []
        if not values:
            return HTTPStatus.LENGTH_REQUIRED, "a Content-Length is required"
        digits = {v.strip() for v in values}
        if len(digits) > 1:  # which one the body follows is anyone's guess (request smuggling)
            return HTTPStatus.BAD_REQUEST, f"Content-Length is given {len(values)} times, with different values"
        raw = digits.pop()
        # ASCII digits only: str.isdigit also takes "²" and other digits that int() refuses.
        if not _DIGITS.fullmatch(raw):
            return HTTPStatus.BAD_REQUEST, f"Content-Length must be a number of bytes (digits 0-9), got {raw[:40]!r}"
        if len(raw.lstrip("0")) > len(str(MAX_BODY)):  # int() refuses over 4,300 digits
            return HTTPStatus.REQUEST_ENTITY_TOO_LARGE, f"Content-Length is over the limit of {MAX_BODY} bytes"
        length = int(raw.lstrip("0") or "0")
        if length > MAX_BODY:
            return HTTPStatus.REQUEST_ENTITY_TOO_LARGE, f"the body must be at most {MAX_BODY} bytes, got Content-Length {length}"
        if length == 0:
            return HTTPStatus.BAD_REQUEST, "the body is empty"
        return length

    def do_GET(self) -> None:  # noqa: N802 - the stdlib's name
        if (why := self._foreign()) is not None:
            self._error(HTTPStatus.FORBIDDEN, why)
        elif self._route() in ("/v1/models", "/models"):
            self._send(HTTPStatus.OK, {"object": "list", "data": [_MODEL_CARD]})
        elif self._route().startswith(("/v1/models/", "/models/")):
            name = unquote(self._route().partition("/models/")[2])
            if name == MODEL:
                self._send(HTTPStatus.OK, _MODEL_CARD)
            else:
                self._unknown_model(name)
        else:
            self._error(HTTPStatus.NOT_FOUND, f"no route {self.path}")

    def do_POST(self) -> None:  # noqa: N802 - the stdlib's name
        if self._route() not in ("/v1/chat/completions", "/chat/completions"):
            self._error(HTTPStatus.NOT_FOUND, f"no route {self.path}", close=True)
            return
        if (why := self._foreign()) is not None:
            self._error(HTTPStatus.FORBIDDEN, why, close=True)
            return
        media = self.headers.get("Content-Type", "").split(";")[0].strip().lower()
        if media != "application/json":
            self._error(HTTPStatus.UNSUPPORTED_MEDIA_TYPE, f"the body must be application/json, got {media or 'no Content-Type'}",
                        close=True)
            return
        length = self._body_length()
        if isinstance(length, tuple):
            self._error(*length, close=True)
            return
        try:
            raw = json.loads(self.rfile.read(length))
            messages = raw.get("messages") if isinstance(raw, dict) else None
            if isinstance(messages, list) and len(messages) > MAX_MESSAGES:
                raise ValueError(f"messages: {len(messages)} messages, at most {MAX_MESSAGES} are answered")
            body = _ChatRequest.model_validate(raw)
        except (ValueError, RecursionError) as err:  # ValidationError is a ValueError
            self._error(HTTPStatus.BAD_REQUEST, f"malformed chat request: {_first_line(err)}", "messages")
            return
        if body.response_format is not None and not self.server.accept_response_format:
            self._error(HTTPStatus.BAD_REQUEST, "response_format is not supported", "response_format")
            return
        try:
            content = self.server.reasoner.reply([m.model_dump() for m in body.messages])
        except (ProtocolError, KeyError, TypeError, ValueError, RecursionError) as err:
            # A request the reasoner cannot read is the client's fault; answer, do not drop it.
            self._error(HTTPStatus.BAD_REQUEST, f"cannot answer these messages: {_first_line(err)}", "messages")
            return
        except Exception as err:  # a fault of the reasoner's: still an answer, and one line here
            print(f"lvd llm serve: the reasoner failed: {type(err).__name__}: {_first_line(err)}", file=sys.stderr)
            self._send(HTTPStatus.INTERNAL_SERVER_ERROR, {"error": {
                "message": f"the reasoner failed: {type(err).__name__}", "type": "server_error", "param": None, "code": None}})
            return
        # After the request is read: a malformed one is a 400 whatever it names as its model.
        if body.model is not None and body.model != MODEL:
            self._unknown_model(body.model)
            return
        self._send(
            HTTPStatus.OK,
            {
                "id": f"chatcmpl-{uuid.uuid4().hex}",
                "object": "chat.completion",
                "created": int(time.time()),
                "model": body.model or MODEL,
                "system_fingerprint": "lvd-rules",
                "choices": [
                    {
                        "index": 0,
                        "message": {"role": "assistant", "content": content, "refusal": None},
                        "finish_reason": "stop",
                        "logprobs": None,
                    }
                ],
                "usage": {"prompt_tokens": 0, "completion_tokens": 0, "total_tokens": 0},
            },
        )


def _first_line(err: Exception) -> str:
    """Returns an error's message on one line, at most 300 characters (pydantic's span several)."""
    if isinstance(err, ValidationError):
        first = err.errors()[0]
        loc = ".".join(str(p) for p in first["loc"]) or "body"
        return f"{loc}: {first['msg']}" + (f" (and {err.error_count() - 1} more)" if err.error_count() > 1 else "")
    text = " ".join(str(err).split())
    return text[:300] or type(err).__name__


def serve(
    domains: Sequence[Domain],
    host: str = "127.0.0.1",
    port: int = 0,
    accept_response_format: bool = True,
    background: bool = True,
    timeout: float = TIMEOUT,
) -> ReasonerServer:
    """Returns the server bound to host:port (0: a free port), serving in a daemon thread.

    Stop it with `server.shutdown(); server.server_close()`. With background=False the call
    serves until interrupted.
    """
    server = ReasonerServer((host, port), domains, accept_response_format, timeout)
    if background:
        # A short poll interval lets shutdown() return promptly (tests start and stop it often).
        threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05}, name="lvd-llm-serve", daemon=True).start()
    else:
        server.serve_forever()
    return server
