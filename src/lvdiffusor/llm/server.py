"""The rules reasoner served as an OpenAI-compatible chat endpoint (`lvd llm serve`).

POST /v1/chat/completions answers the protocol's messages with the reasoner's JSON, in the
shape of an OpenAI chat completion; GET /v1/models lists the one model. It is meant for
localhost: it lets the `openai` backend, and any tool that speaks the OpenAI API, be tested
end to end without a model. The standard library's ThreadingHTTPServer is all it needs.
"""

from __future__ import annotations

import json
import threading
import time
import uuid
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any, Sequence

from lvdiffusor.domains import Domain
from lvdiffusor.llm.protocol import ProtocolError
from lvdiffusor.llm.rules import RulesReasoner

MODEL = "lvd-rules"
MAX_BODY = 4 * 1024 * 1024


class ReasonerServer(ThreadingHTTPServer):
    """An HTTP server that answers chat completions with the rules reasoner."""

    daemon_threads = True

    def __init__(self, address: tuple[str, int], domains: Sequence[Domain], accept_response_format: bool = True):
        self.reasoner = RulesReasoner(domains)
        # False mimics servers that refuse structured outputs with HTTP 400 (to test the fallback).
        self.accept_response_format = accept_response_format
        super().__init__(address, _Handler)

    @property
    def base_url(self) -> str:
        host, port = self.server_address[:2]
        return f"http://{host}:{port}/v1"


class _Handler(BaseHTTPRequestHandler):
    server: ReasonerServer
    protocol_version = "HTTP/1.1"
    # Headers and body leave in one segment: otherwise Nagle and delayed ACKs add ~40 ms a request.
    disable_nagle_algorithm = True
    wbufsize = -1

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - the stdlib's name
        pass  # requests carry no secrets, but one line per scene is noise

    def _send(self, status: int, body: dict[str, Any]) -> None:
        data = json.dumps(body).encode("utf-8")
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def _error(self, status: HTTPStatus, message: str, param: str | None = None) -> None:
        self._send(status, {"error": {"message": message, "type": "invalid_request_error", "param": param, "code": None}})

    def do_GET(self) -> None:  # noqa: N802 - the stdlib's name
        if self.path.rstrip("/") in ("/v1/models", "/models"):
            self._send(HTTPStatus.OK, {"object": "list", "data": [{"id": MODEL, "object": "model", "owned_by": "lvdiffusor"}]})
        else:
            self._error(HTTPStatus.NOT_FOUND, f"no route {self.path}")

    def do_POST(self) -> None:  # noqa: N802 - the stdlib's name
        if self.path.rstrip("/") not in ("/v1/chat/completions", "/chat/completions"):
            self._error(HTTPStatus.NOT_FOUND, f"no route {self.path}")
            return
        length = int(self.headers.get("Content-Length") or 0)
        if not 0 < length <= MAX_BODY:
            self._error(HTTPStatus.BAD_REQUEST, f"the body must be 1 to {MAX_BODY} bytes")
            return
        try:
            body = json.loads(self.rfile.read(length))
            messages = body["messages"]
            if not isinstance(messages, list):
                raise TypeError("messages must be a list")
        except (ValueError, KeyError, TypeError) as err:
            self._error(HTTPStatus.BAD_REQUEST, f"malformed chat request: {err}", "messages")
            return
        if body.get("response_format") is not None and not self.server.accept_response_format:
            self._error(HTTPStatus.BAD_REQUEST, "response_format is not supported", "response_format")
            return
        try:
            content = self.server.reasoner.reply(messages)
        except (ProtocolError, KeyError, TypeError, ValueError) as err:
            # A request the reasoner cannot read is the client's fault; answer, do not drop it.
            self._error(HTTPStatus.BAD_REQUEST, f"cannot answer these messages: {err}", "messages")
            return
        self._send(
            HTTPStatus.OK,
            {
                "id": f"chatcmpl-{uuid.uuid4().hex}",
                "object": "chat.completion",
                "created": int(time.time()),
                "model": str(body.get("model") or MODEL),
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


def serve(
    domains: Sequence[Domain],
    host: str = "127.0.0.1",
    port: int = 0,
    accept_response_format: bool = True,
    background: bool = True,
) -> ReasonerServer:
    """Returns the server bound to host:port (0: a free port), serving in a daemon thread.

    Stop it with `server.shutdown(); server.server_close()`. With background=False the call
    serves until interrupted.
    """
    server = ReasonerServer((host, port), domains, accept_response_format)
    if background:
        # A short poll interval lets shutdown() return promptly (tests start and stop it often).
        threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05}, name="lvd-llm-serve", daemon=True).start()
    else:
        server.serve_forever()
    return server
