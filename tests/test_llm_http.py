"""The `openai` backend end to end over real HTTP, against the served rules reasoner."""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request

import pytest

from lvdiffusor.llm import BackendError, LlmConfigError, Refiner, RulesBackend, make_backend, make_llm
from lvdiffusor.llm.client import OpenAIBackend
from lvdiffusor.llm.server import serve
from lvdiffusor.scene import Scene
from lvdiffusor.scene import SceneObject as O

SECRET = "sk-test-0123456789-never-log-me"


@pytest.fixture()
def server(domains):
    srv = serve(list(domains.values()), port=0)
    yield srv
    srv.shutdown()
    srv.server_close()


@pytest.fixture()
def refusing_server(domains):
    srv = serve(list(domains.values()), port=0, accept_response_format=False)
    yield srv
    srv.shutdown()
    srv.server_close()


def openai_cfg(base_url: str, **extra) -> dict:
    return {"_target_": "lvdiffusor.llm.client.OpenAIBackend", "name": "openai", "base_url": base_url, "model": "lvd-rules",
            "api_key_env": "LVD_TEST_LLM_KEY",
            "timeout": 10.0, "max_retries": 0, "temperature": 0.0, "seed": 0, "json_schema": True,
            "max_reasks": 1, "cache": "replay_or_call", "examples": "conf/llm/examples"} | extra


def wrong_handed(scene_id="s0"):
    return Scene(scene_id, [
        O("plate", 0.26, 0.26, 0.0, -0.02, 0.95), O("fork", 0.03, 0.18, -0.17, -0.02, 0.9),
        O("knife", 0.02, 0.21, 0.16, -0.02, 0.9), O("knife", 0.02, 0.21, 0.3, 0.1, 0.4),
        O("glass", 0.08, 0.08, 0.2, 0.2, 0.8),
    ])


def test_round_trip_matches_the_embedded_reasoner(server, dinner_left, monkeypatch, tmp_path):
    monkeypatch.setenv("LVD_TEST_LLM_KEY", SECRET)
    llm = make_llm(openai_cfg(server.base_url), dinner_left, cache_root=tmp_path)
    assert isinstance(llm.backend, OpenAIBackend)
    remote = llm.refine(wrong_handed())
    local = Refiner(RulesBackend([dinner_left], temperature=0.0, seed=0), dinner_left).refine(wrong_handed())
    assert remote.accepted and local.accepted
    assert remote.scene.positions().tolist() == local.scene.positions().tolist()
    assert remote.removed == local.removed and remote.removed[0]["category"] == "knife"
    assert llm.backend.structured  # the served reasoner accepts response_format
    assert remote.scene.meta["llm"] == "openai:lvd-rules"
    # The key is in no transcript and no cache entry.
    assert SECRET not in json.dumps(remote.transcript)
    assert all(SECRET not in p.read_text() for p in tmp_path.rglob("*.json"))
    # Text-only over HTTP too.
    layout = llm.layout_from_objects("t0", [O("plate", 0.26, 0.26), O("fork", 0.03, 0.18), O("knife", 0.02, 0.21)])
    assert layout.accepted


def test_a_server_that_refuses_response_format_gets_plain_text(refusing_server, dinner_left, monkeypatch):
    monkeypatch.setenv("LVD_TEST_LLM_KEY", SECRET)
    backend = make_backend(openai_cfg(refusing_server.base_url), [dinner_left])
    outcome = Refiner(backend, dinner_left).refine(wrong_handed())
    assert outcome.accepted
    assert not backend.structured


def test_an_unreachable_endpoint_stops_with_one_clear_error(dinner_left):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again: nothing listens there
    backend = make_backend(openai_cfg(f"http://127.0.0.1:{port}/v1", timeout=2.0), [dinner_left])
    with pytest.raises(BackendError, match=rf"http://127.0.0.1:{port}/v1 is not reachable"):
        Refiner(backend, dinner_left).refine(wrong_handed())


def test_the_key_comes_from_the_named_variable_only(monkeypatch, dinner_left):
    monkeypatch.delenv("LVD_TEST_LLM_KEY", raising=False)
    with pytest.raises(LlmConfigError, match="LVD_TEST_LLM_KEY"):
        make_backend(openai_cfg("https://api.example.com/v1"), [dinner_left])
    # A local server needs none.
    assert make_backend(openai_cfg("http://127.0.0.1:9/v1"), [dinner_left]).model == "lvd-rules"
    with pytest.raises(LlmConfigError, match="params.yaml llm.name: must be one of"):
        make_backend({"name": "gpt5"}, [dinner_left])


def test_malformed_requests_get_http_400(server):
    def post(body: bytes):
        req = urllib.request.Request(f"{server.base_url}/chat/completions", data=body,
                                     headers={"Content-Type": "application/json"})
        try:
            urllib.request.urlopen(req, timeout=5)
        except urllib.error.HTTPError as err:
            return err.code, json.loads(err.read())
        raise AssertionError("expected an HTTP error")

    code, body = post(b"not json")
    assert code == 400 and "malformed chat request" in body["error"]["message"]
    code, body = post(json.dumps({"messages": [{"role": "user", "content": "hello"}]}).encode())
    assert code == 400 and "items block" in body["error"]["message"]
    with urllib.request.urlopen(f"{server.base_url}/models", timeout=5) as r:
        assert json.loads(r.read())["data"][0]["id"] == "lvd-rules"


def test_lvd_llm_serve_answers_until_stopped(root, dinner_left, monkeypatch):
    lvd = os.path.join(os.path.dirname(sys.executable), "lvd")
    proc = subprocess.Popen([lvd, "llm", "serve", "--port", "0", "--params", str(root / "params.yaml")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=root)
    try:
        line = proc.stdout.readline()
        m = re.search(r"at (http://127\.0\.0\.1:\d+/v1)", line)
        assert m, (line, proc.stderr.read() if proc.poll() is not None else "")
        monkeypatch.setenv("LVD_TEST_LLM_KEY", SECRET)
        outcome = Refiner(make_backend(openai_cfg(m.group(1)), [dinner_left]), dinner_left).refine(wrong_handed())
        assert outcome.accepted
    finally:
        proc.terminate()
        proc.wait(timeout=10)


# --- hardening (issue 11): every request gets an HTTP answer, and no web page gets one ---------


def raw_request(server, request: bytes, timeout: float = 30.0) -> tuple[int, dict, bytes]:
    """Returns the status, headers and body of the answer to the raw bytes of a request."""
    import http.client

    host, port = server.server_address[:2]
    with socket.create_connection((host, port), timeout=timeout) as sock:
        sock.sendall(request)
        response = http.client.HTTPResponse(sock)
        response.begin()
        return response.status, dict(response.getheaders()), response.read()


def post_raw(server, body: bytes, **headers) -> tuple[int, dict, bytes]:
    head = {"Host": "127.0.0.1", "Content-Type": "application/json", "Content-Length": str(len(body))} | headers
    lines = "".join(f"{k}: {v}\r\n" for k, v in head.items() if v is not None)
    return raw_request(server, f"POST /v1/chat/completions HTTP/1.1\r\n{lines}\r\n".encode() + body)


def test_only_json_from_local_clients_is_answered(server):
    body = json.dumps({"messages": [{"role": "user", "content": "hello"}]}).encode()
    for ctype in ("text/plain", "application/x-www-form-urlencoded", "multipart/form-data; boundary=x", None):
        status, headers, data = post_raw(server, body, **{"Content-Type": ctype})
        assert status == 415 and headers["Connection"] == "close", (ctype, data)
    assert post_raw(server, body, **{"Content-Type": "application/json; charset=utf-8"})[0] == 400  # read: no items
    # A page of another site (or one that rebound its DNS name to 127.0.0.1) is refused.
    for header, value in (("Origin", "https://evil.example"), ("Origin", "null"), ("Host", "evil.example:8765"),
                          ("Host", "127.0.0.1.evil.example")):
        status, _, data = post_raw(server, body, **{header: value})
        assert status == 403 and json.loads(data)["error"]["message"], (header, value)
    status, _, _ = post_raw(server, body, Origin=f"http://localhost:{server.server_address[1]}")
    assert status == 400  # a local page is fine (and this body has no items block)


@pytest.mark.parametrize("headers, status", [
    ({"Content-Length": "abc"}, 400), ({"Content-Length": "-5"}, 400), ({"Content-Length": "1e3"}, 400),
    ({"Content-Length": "0"}, 400), ({"Content-Length": None}, 411), ({"Content-Length": str(10**12)}, 413),
    ({"Content-Length": None, "Transfer-Encoding": "chunked"}, 411),
])
def test_a_bad_content_length_gets_a_4xx_answer(server, headers, status):
    got, answer_headers, data = post_raw(server, b"", **headers)
    assert got == status and "error" in json.loads(data)
    assert answer_headers["Connection"] == "close"  # the unread body is never taken for a request


@pytest.mark.parametrize("messages, where", [
    ([1, "x", None], "messages.0"),
    (["hello"], "messages.0"),
    ([{"content": "no role"}], "messages.0.role"),
    ([{"role": "user", "content": 7}], "messages.0.content"),
    ([], "messages"),
    ({"role": "user"}, "messages"),
])
def test_malformed_messages_get_http_400(server, messages, where):
    status, _, data = post_raw(server, json.dumps({"messages": messages}).encode())
    assert status == 400
    message = json.loads(data)["error"]["message"]
    assert message.startswith(f"malformed chat request: {where}"), message


def test_an_items_block_that_no_table_holds_gets_http_400(server, dinner):
    from lvdiffusor.llm.protocol import MAX_ITEMS, items_block, user_message

    block = items_block("refine", dinner, wrong_handed().objects)
    cases = {
        "items.0.width": dict(block, items=[dict(block["items"][0], width=1e308)] + block["items"][1:]),
        "items.1.x": dict(block, items=[block["items"][0], dict(block["items"][1], x=float("nan"))]),
        "items: ": dict(block, items=block["items"] * (MAX_ITEMS // len(block["items"]) + 1)),
        "workspace.width": dict(block, workspace={"width": "0.9", "height": 0.6}),
    }
    for where, bad in cases.items():
        body = json.dumps({"messages": [{"role": "user", "content": user_message(bad)}]}).encode()
        status, _, data = post_raw(server, body)
        assert status == 400 and where in json.loads(data)["error"]["message"], (where, data)


def test_silent_connections_are_closed_and_free_their_threads(domains):
    srv = serve(list(domains.values()), port=0, timeout=1.0)
    host, port = srv.server_address[:2]
    earlier = set(threading.enumerate())  # other tests' servers may still have handlers about
    sockets = []
    try:
        for k in range(40):  # half-open: nothing, a request line, headers without their end
            s = socket.create_connection((host, port), timeout=30)
            s.sendall([b"", b"POST /v1/chat/completions HTTP/1.1\r\n", b"GET /v1/models HTTP/1.1\r\nHost: x"][k % 3])
            sockets.append(s)
        with urllib.request.urlopen(f"{srv.base_url}/models", timeout=30) as r:  # served meanwhile
            assert r.status == 200
        for s in sockets:
            s.settimeout(60)
            assert s.recv(1024) == b""  # the server hung up, after its timeout, without an answer
        handlers = [t for t in threading.enumerate() if t not in earlier and "process_request" in t.name]
        deadline = time.monotonic() + 60
        while handlers and time.monotonic() < deadline:
            time.sleep(0.1)
            handlers = [t for t in handlers if t.is_alive()]
        assert not handlers
    finally:
        for s in sockets:
            s.close()
        srv.shutdown()
        srv.server_close()
