"""Credentials in URLs are masked wherever a URL is logged or written (issue 11)."""

from __future__ import annotations

import io
import logging

import pytest

from lvdiffusor.redact import install_log_redaction, redact_text, redact_url

SECRET = "tok-5e4d-never-logged"


@pytest.mark.parametrize("url, expected", [
    (f"http://user:{SECRET}@host/v1", "http://***@host/v1"),
    (f"https://{SECRET}@host:8443/v1", "https://***@host:8443/v1"),
    (f"https://host/v1?api_key={SECRET}&api-version=2024", "https://host/v1?api_key=***&api-version=2024"),
    (f"https://host/v1?x=1&access_token={SECRET}&my_secret={SECRET}", "https://host/v1?x=1&access_token=***&my_secret=***"),
    ("http://127.0.0.1:8765/v1", "http://127.0.0.1:8765/v1"),  # nothing to hide: unchanged
    ("https://host/v1?model=a+b&x=%20", "https://host/v1?model=a+b&x=%20"),
    (f"http://u:{SECRET}@[::1", "http://***@[::1"),  # unparseable, still masked
    ("not a url", "not a url"),
])
def test_redact_url(url, expected):
    assert redact_url(url) == expected
    assert SECRET not in redact_url(url)


def test_redact_text_masks_every_url_in_a_line():
    line = f"0:llm.base_url='http://u:{SECRET}@h:8/v1',llm.model=m and https://x/?token={SECRET} done"
    assert redact_text(line) == "0:llm.base_url='http://***@h:8/v1',llm.model=m and https://x/?token=*** done"
    assert redact_text("a" * 100_000 + "://") == "a" * 100_000 + "://"  # no quadratic search either


def test_log_records_of_any_logger_are_redacted():
    install_log_redaction()
    install_log_redaction()  # idempotent
    stream = io.StringIO()
    handler = logging.StreamHandler(stream)
    log = logging.getLogger("httpx-like")
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    try:
        log.info('HTTP Request: %s %s "%s"', "POST", f"http://u:{SECRET}@127.0.0.1/v1/chat/completions", "200 OK")
        log.info("no url here %d", 5)
    finally:
        log.removeHandler(handler)
    assert stream.getvalue().splitlines() == [
        'HTTP Request: POST http://***@127.0.0.1/v1/chat/completions "200 OK"', "no url here 5"]


def test_mlflow_params_and_tags_are_redacted():
    from lvdiffusor.jobs.tracking import Run

    logged = {}

    class FakeMlflow:
        def log_params(self, params):
            logged.update(params)

        def set_tags(self, tags):
            logged.update(tags)

    run = Run(FakeMlflow())
    run.log_params({"llm": {"base_url": f"http://u:{SECRET}@h/v1", "api_key_env": "OPENAI_API_KEY"}})
    run.set_tags({"hydra_job": f"0:llm.base_url=http://u:{SECRET}@h/v1"})
    assert logged == {"llm.base_url": "http://***@h/v1", "llm.api_key_env": "OPENAI_API_KEY",
                      "hydra_job": "0:llm.base_url=http://***@h/v1"}


def test_preflight_and_client_errors_are_redacted(monkeypatch):
    from lvdiffusor.llm.backend import public_url
    from lvdiffusor.llm.client import LlmConfigError, resolve_key
    from lvdiffusor.preflight import check

    url = f"http://u:{SECRET}@127.0.0.1:9/v1"
    missing = check({"llm": {"name": "openai", "base_url": url, "api_key_env": "LVD_NO_SUCH_KEY"}}, ("llm",))
    assert missing == ["llm: endpoint http://***@127.0.0.1:9/v1 is not reachable"]
    with pytest.raises(LlmConfigError) as err:
        resolve_key({"base_url": f"https://u:{SECRET}@api.example.com/v1", "api_key_env": ""})
    assert SECRET not in str(err.value) and "https://***@api.example.com/v1" in str(err.value)
    assert public_url(url) == redact_url(url)  # one redaction for transcripts and the cache too


def test_preflight_reaches_an_endpoint_behind_userinfo(domains):
    """urllib takes userinfo for part of the host: the probe goes without it."""
    from lvdiffusor.llm.server import serve
    from lvdiffusor.preflight import endpoint_reachable

    srv = serve(list(domains.values()), port=0)
    try:
        host, port = srv.server_address[:2]
        assert endpoint_reachable(f"http://u:{SECRET}@{host}:{port}/v1")
    finally:
        srv.shutdown()
        srv.server_close()
