"""A hostile or broken LLM endpoint, credentials in the LLM config, and `lvd llm serve`'s edges
(issue 28): every case is an answer that is re-asked, or one line; never a traceback."""

from __future__ import annotations

import json
import socket
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from lvdiffusor.errors import LvdError
from lvdiffusor.llm import BackendError, LlmConfigError, Refiner, load_llm_config
from lvdiffusor.llm.client import OpenAIBackend
from lvdiffusor.llm.server import serve
from lvdiffusor.scene import Scene
from lvdiffusor.scene import SceneObject as O

SECRET = "tok-28-never-shown"
DEEP = 100_000
DIGITS = "9" * 5000


def openai_cfg(base_url: str, **extra) -> dict:
    return {"name": "openai", "base_url": base_url, "model": "lvd-rules", "api_key_env": None,
            "timeout": 10.0, "max_retries": 0, "temperature": 0.0, "seed": 0, "json_schema": True,
            "max_reasks": 1, "cache": "call", "examples": "conf/llm/examples"} | extra


def client(cfg: dict) -> OpenAIBackend:
    """The openai backend of a checked `llm` block (what make_backend builds)."""
    return OpenAIBackend(load_llm_config(cfg).model_dump())


def wrong_handed():
    return Scene("s0", [
        O("plate", 0.26, 0.26, 0.0, -0.02, 0.95), O("fork", 0.03, 0.18, -0.17, -0.02, 0.9),
        O("knife", 0.02, 0.21, 0.16, -0.02, 0.9), O("glass", 0.08, 0.08, 0.2, 0.2, 0.8),
    ])


# --- a hostile endpoint: a real HTTP server on 127.0.0.1 that answers what the test says --------


class _Hostile(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"

    def log_message(self, format, *args):  # noqa: A002
        pass

    def do_POST(self):  # noqa: N802
        self.rfile.read(int(self.headers.get("Content-Length") or 0))
        self.server.requests += 1
        try:
            self.server.reply(self)
        except OSError:  # the client gave up (a timeout): nothing more to send
            self.close_connection = True


class HostileServer(ThreadingHTTPServer):
    daemon_threads = True

    def __init__(self, reply):
        self.reply = reply
        self.requests = 0
        super().__init__(("127.0.0.1", 0), _Hostile)
        threading.Thread(target=self.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True).start()

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.server_address[1]}/v1"

    def close(self):
        self.shutdown()
        self.server_close()


def body_reply(body: bytes, ctype: str = "application/json", status: int = 200):
    def reply(h: BaseHTTPRequestHandler) -> None:
        h.send_response(status)
        h.send_header("Content-Type", ctype)
        h.send_header("Content-Length", str(len(body)))
        h.end_headers()
        h.wfile.write(body)
    return reply


def completion(content: bytes, message: bytes | None = None) -> bytes:
    message = message if message is not None else b'{"role":"assistant","content":' + content + b'}'
    return (b'{"id":"c1","object":"chat.completion","created":0,"model":"lvd-rules","choices":'
            b'[{"index":0,"message":' + message + b',"finish_reason":"stop"}]}')


def answer_text(objects: str) -> bytes:
    return json.dumps('{"requirements":"r","objects":[' + objects + '],"removed":[],"rejection":null}').encode()


SHAPES = {
    "content nested 100,000 deep (lists)": completion(b"[" * DEEP + b"]" * DEEP),
    "content nested 100,000 deep (objects)": completion(b'{"a":' * DEEP + b"1" + b"}" * DEEP),
    "answer text nested 100,000 deep": completion(json.dumps("[" * DEEP + "]" * DEEP).encode()),
    "a body nested 100,000 deep": b"[" * DEEP + b"]" * DEEP,
    "content a number of 5,000 digits": completion(DIGITS.encode()),
    "created a number of 5,000 digits": completion(b'"{}"').replace(b'"created":0', b'"created":' + DIGITS.encode()),
    "an id of 5,000 digits in the answer": completion(answer_text(
        '{"id":' + DIGITS + ',"category":"plate","width":0.26,"height":0.26,"x":0,"y":0}')),
    "an x of 5,000 digits in the answer": completion(answer_text(
        '{"id":0,"category":"plate","width":0.26,"height":0.26,"x":' + DIGITS + '.5,"y":0}')),
    "content an int": completion(b"7"),
    "content a dict": completion(b'{"requirements":"r","objects":[],"removed":[],"rejection":null}'),
    "content a list": completion(b'["a"]'),
    "content a bool": completion(b"true"),
    "refusal a dict": completion(b"", message=b'{"role":"assistant","content":null,"refusal":{"a":1}}'),
    "message a string": completion(b"", message=b'"hello"'),
    "choices holding strings": b'{"id":"c1","object":"chat.completion","choices":["a","b"]}',
    "choices a dict": b'{"id":"c1","object":"chat.completion","choices":{"0":{"message":{"content":"x"}}}}',
    "choices null": b'{"id":"c1","object":"chat.completion","choices":null}',
    "a body that is not JSON": b"<html>502 Bad Gateway</html>",
    "a body that is not UTF-8": b'{"choices":"\xff\xfe"}',
    "an empty body": b"",
    "a body that is a JSON list": b'[{"choices":[]}]',
    "a body that is a JSON string": b'"chat.completion"',
    "a body that is JSON null": b"null",
}


# Every shape as JSON; the bodies that are no completion as HTML too (what a proxy's error page is).
CASES = [(s, "application/json") for s in sorted(SHAPES)] + [(s, "text/html") for s in sorted(SHAPES) if s.startswith("a body")]


@pytest.mark.parametrize("shape, ctype", CASES)
def test_a_hostile_answer_is_rejected_never_a_traceback(dinner_left, shape, ctype):
    srv = HostileServer(body_reply(SHAPES[shape], ctype))
    try:
        backend = client(openai_cfg(srv.base_url))
        try:
            outcome = Refiner(backend, dinner_left, max_reasks=1).refine(wrong_handed())
        except LvdError as err:  # reported in one line
            assert "\n" not in str(err) and len(str(err)) < 500, str(err)
        else:  # or a rejected answer, re-asked like any other
            assert not outcome.accepted and outcome.reason and "\n" not in outcome.reason, outcome.reason
            assert len(outcome.reason) < 1000 and srv.requests == 2, (srv.requests, outcome.reason[:300])
            json.dumps(outcome.transcript)  # the transcript can be written
    finally:
        srv.close()


@pytest.mark.parametrize("status, body", [
    (404, b"<html>not found</html>"), (404, b'{"error": "no"}'), (404, b'{"error": {"code": [1], "param": {"a": 1}}}'),
    (500, b"[" * DEEP + b"]" * DEEP), (429, b"[1]"), (400, DIGITS.encode()), (401, b"\xff"),
])
def test_a_hostile_error_answer_is_one_line(dinner_left, status, body):
    srv = HostileServer(body_reply(body, status=status))
    try:
        backend = client(openai_cfg(srv.base_url, json_schema=False))
        with pytest.raises(BackendError) as err:
            Refiner(backend, dinner_left, max_reasks=0).refine(wrong_handed())
        assert str(status) in str(err.value) and "\n" not in str(err.value), str(err.value)
    finally:
        srv.close()


def trickle(headers_too: bool, delay: float = 0.3):
    """One byte every `delay` seconds: each read is quick, the whole answer is not."""
    body = completion(b'"{}"')

    def reply(h: BaseHTTPRequestHandler) -> None:
        head = f"HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: {len(body)}\r\n\r\n".encode()
        if not headers_too:
            h.wfile.write(head)
            h.wfile.flush()
            head = b""
        for k in range(min(len(head + body), 20)):  # at most 6 s, whoever gives up first
            h.wfile.write((head + body)[k:k + 1])
            h.wfile.flush()
            time.sleep(delay)
        h.close_connection = True
    return reply


@pytest.mark.parametrize("headers_too", [False, True], ids=["slow body", "slow headers"])
def test_llm_timeout_bounds_the_whole_answer(dinner_left, headers_too):
    srv = HostileServer(trickle(headers_too))
    try:
        backend = client(openai_cfg(srv.base_url, timeout=1.0))
        start = time.monotonic()
        with pytest.raises(BackendError, match=r"did not answer in time \(llm.timeout\)"):
            Refiner(backend, dinner_left, max_reasks=0).refine(wrong_handed())
        assert time.monotonic() - start < 3.0
    finally:
        srv.close()


# --- credentials come from the environment only --------------------------------------------------


@pytest.mark.parametrize("url", [
    f"http://user:{SECRET}@127.0.0.1:8765/v1",
    f"http://{SECRET}@127.0.0.1/v1",
    f"http://user:pa/{SECRET}@host/v1",
    f"http://user:pa#{SECRET}@host/v1",
    f"http://user:pa?{SECRET}@host/v1",
    f"https://host/v1?api_key={SECRET}",
    f"https://host/v1?x=1&Password={SECRET}",
    f"https://host/v1#access_token={SECRET}",
    f"https://host/v1?X-Amz-Signature={SECRET}",
])
def test_a_base_url_with_credentials_is_refused_in_one_line(url, dinner_left):
    for make in (load_llm_config, client):
        with pytest.raises(LlmConfigError) as err:
            make(openai_cfg(url, api_key_env="LVD_LLM_KEY_28"))
        line = str(err.value)
        assert line.startswith("params.yaml llm.base_url: ") and "\n" not in line, line
        assert SECRET not in line and "LVD_LLM_KEY_28" in line and "llm.api_key_env" in line, line


@pytest.mark.parametrize("url", ["ftp://host/v1", "host:8000/v1", "http:///v1", "http://host:99999/v1",
                                 "http://[::1/v1", "http://ho st/v1"])
def test_a_base_url_that_no_client_can_use_is_one_line(url):
    with pytest.raises(LlmConfigError, match=r"^params.yaml llm.base_url: "):
        load_llm_config(openai_cfg(url))


@pytest.mark.parametrize("url, expected", [
    (f"https://host/v1?pass={SECRET}", "https://host/v1?pass=***"),
    (f"https://host/v1?pwd={SECRET}&api-version=2024", "https://host/v1?pwd=***&api-version=2024"),
    (f"https://host/v1#token={SECRET}", "https://host/v1#token=***"),
    (f"https://host/v1?a=1#x=2&id_token={SECRET}", "https://host/v1?a=1#x=2&id_token=***"),
    (f"https://host/v1?X-Amz-Credential={SECRET}&X-Amz-Signature={SECRET}",
     "https://host/v1?X-Amz-Credential=***&X-Amz-Signature=***"),
    (f"https://host/v1?sessionid={SECRET}&db.password={SECRET}&Bearer={SECRET}",
     "https://host/v1?sessionid=***&db.password=***&Bearer=***"),
    (f"http://user:pa/{SECRET}@host/v1", "http://***@host/v1"),
    (f"http://user:pa#{SECRET}@host/v1", "http://***@host/v1"),
    (f"http://user:pa?{SECRET}@host/v1", "http://***@host/v1"),
    ("https://host/v1?model=a+b&x=%20#top", "https://host/v1?model=a+b&x=%20#top"),
    ("https://registry.example/@scope/pkg", "https://registry.example/@scope/pkg"),
])
def test_secrets_anywhere_in_a_url_are_masked(url, expected):
    from lvdiffusor.redact import redact_text, redact_url

    assert redact_url(url) == expected
    assert redact_text(f"error at '{url}' here") == f"error at '{expected}' here"


def test_the_key_itself_as_the_variable_name_is_refused():
    with pytest.raises(LlmConfigError) as err:
        load_llm_config(openai_cfg("https://host/v1", api_key_env=f"sk-proj-{SECRET}"))
    assert str(err.value).startswith("params.yaml llm.api_key_env: ") and SECRET not in str(err.value)


# --- `lvd llm serve` --------------------------------------------------------------------------------


@pytest.fixture()
def server(domains):
    srv = serve(list(domains.values()), port=0, timeout=2.0)
    yield srv
    srv.shutdown()
    srv.server_close()


def raw(server, request: bytes) -> tuple[int, dict, bytes]:
    import http.client

    with socket.create_connection(server.server_address[:2], timeout=30) as sock:
        sock.sendall(request)
        response = http.client.HTTPResponse(sock)
        response.begin()
        return response.status, dict(response.getheaders()), response.read()


def post(server, body: bytes, head: str = "") -> tuple[int, dict, bytes]:
    head = head or f"Content-Length: {len(body)}\r\n"
    # http.server reads header bytes as latin-1: "\xb2" is "²", which str.isdigit accepts
    return raw(server, (f"POST /v1/chat/completions HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                        f"Content-Type: application/json\r\n{head}\r\n").encode("latin-1") + body)


@pytest.mark.parametrize("length", ["²", "1³", "¹", " ²", "9" * 5000, "1_0", "+12"])
def test_a_content_length_that_is_not_ascii_digits_gets_400(server, length):
    status, headers, data = post(server, b"{}", f"Content-Length: {length}\r\n")
    assert status in (400, 413) and "Content-Length" in json.loads(data)["error"]["message"], data
    assert headers["Connection"] == "close"
    # 5,001 digits that int() refuses, though the number is 2: the body is read, and answered
    status, _, data = post(server, b"{}", f"Content-Length: {'0' * 5000}2\r\n")
    assert status == 400 and "messages" in json.loads(data)["error"]["message"], data


def test_two_different_content_lengths_get_400(server):
    status, _, data = post(server, b"{}", "Content-Length: 2\r\nContent-Length: 20\r\n")
    assert status == 400 and "Content-Length" in json.loads(data)["error"]["message"], data


def test_an_unknown_model_gets_404_like_openai(server, dinner_left):
    from lvdiffusor.llm.protocol import build_messages

    messages = build_messages("refine", dinner_left, wrong_handed().objects)
    status, _, data = post(server, json.dumps({"model": "lvd-rulez", "messages": messages}).encode())
    error = json.loads(data)["error"]
    assert status == 404 and error["code"] == "model_not_found" and error["param"] == "model", data
    assert "lvd-rulez" in error["message"] and error["type"] == "invalid_request_error"
    for body in ({"model": "lvd-rules", "messages": messages}, {"messages": messages}):
        assert post(server, json.dumps(body).encode())[0] == 200
    status, _, data = raw(server, b"GET /v1/models/lvd-rulez HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
    assert status == 404 and json.loads(data)["error"]["code"] == "model_not_found"
    status, _, data = raw(server, b"GET /v1/models/lvd-rules HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
    assert status == 200 and json.loads(data)["id"] == "lvd-rules"


def test_the_client_names_a_mistyped_model_in_one_line(server, dinner_left):
    backend = client(openai_cfg(server.base_url, model="lvd-rulez"))
    with pytest.raises(BackendError) as err:
        Refiner(backend, dinner_left).refine(wrong_handed())
    line = str(err.value)
    assert "'lvd-rulez'" in line and "llm.model" in line and "404" in line and "\n" not in line, line


@pytest.mark.parametrize("port", ["99999", "-1", "65536", "abc", "8e3"])
def test_lvd_llm_serve_refuses_a_port_out_of_range_in_one_line(root, capsys, port):
    from lvdiffusor.cli import main

    try:
        rc = main(["llm", "serve", "--port", port, "--params", str(root / "params.yaml")])
    except SystemExit as err:  # argparse
        rc = err.code
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith("lvd llm: error: --port") and "0 to 65535" in err[0], err


def test_preflight_of_a_malformed_url_is_lines_not_a_traceback(monkeypatch):
    from lvdiffusor.preflight import check

    monkeypatch.delenv("LVD_NO_SUCH_KEY_28", raising=False)
    missing = check({"llm": {"name": "openai", "base_url": f"http://u:{SECRET}@[::1/v1", "api_key_env": "LVD_NO_SUCH_KEY_28"}},
                    ("llm",))
    assert missing and all(SECRET not in line for line in missing), missing
