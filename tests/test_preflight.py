"""The preflight names every missing piece of the real backends in one line."""

from __future__ import annotations

import subprocess
import sys

import pytest

from lvdiffusor import preflight
from lvdiffusor.config import compose, to_dict


def real_params(root, **extra):
    return to_dict(compose(["vlm=sdxl", "detector=grounding_dino", "llm=openai", *extra.get("overrides", [])],
                           config_dir=root / "conf"))


def test_embedded_defaults_need_nothing(params):
    assert preflight.check(to_dict(params)) == []


def test_missing_pieces_are_each_named(root, tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "empty-cache"))
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    params = real_params(root, overrides=["llm.base_url=http://127.0.0.9:9/v1", "llm.api_key_env=LVD_TEST_KEY"])
    monkeypatch.delenv("LVD_TEST_KEY", raising=False)
    missing = preflight.check(params)
    text = "\n".join(missing)
    if not preflight.importlib.util.find_spec("diffusers"):
        assert "package 'diffusers' is not installed" in text
    assert "weights of stabilityai/sdxl-turbo not found" in text
    assert "weights of IDEA-Research/grounding-dino-tiny not found" in text
    assert "endpoint http://127.0.0.9:9/v1 is not reachable" in text
    # 127.x is local: a local server needs no key
    assert "LVD_TEST_KEY" not in text
    with pytest.raises(preflight.PreflightError, match="^preflight failed: .*; .*"):
        preflight.require(params)


def test_key_variable_is_named_for_remote_endpoints(root, monkeypatch):
    monkeypatch.delenv("LVD_TEST_KEY", raising=False)
    monkeypatch.setattr(preflight, "endpoint_reachable", lambda url, timeout=3.0: True)
    params = real_params(root, overrides=["llm.api_key_env=LVD_TEST_KEY"])
    assert "llm: environment variable LVD_TEST_KEY (the API key) is not set" in preflight.check(params, ("llm",))
    monkeypatch.setenv("LVD_TEST_KEY", "sk-test")
    assert preflight.check(params, ("llm",)) == []


def test_weights_found_in_local_folder_or_hub_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path))
    assert not preflight.weights_present("org/model", None)
    (tmp_path / "models--org--model" / "snapshots" / "abc").mkdir(parents=True)
    assert preflight.weights_present("org/model", None)
    assert preflight.weights_present("x/y", str(tmp_path))


def test_cli_fails_fast_with_one_line(root, tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "lvdiffusor.cli", "preflight", "vlm=sdxl", "llm=openai", "llm.base_url=http://127.0.0.9:9/v1"],
        cwd=root, capture_output=True, text=True, timeout=120,
        env={"HF_HUB_CACHE": str(tmp_path), "PATH": "/usr/bin:/bin", "LVD_ROOT": str(root)},
    )
    assert proc.returncode == 2
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("lvd preflight: error: preflight failed:")
    assert "Traceback" not in proc.stderr
    assert "llm: endpoint http://127.0.0.9:9/v1 is not reachable" in err[0]


def test_bad_override_is_one_line(root):
    proc = subprocess.run(
        [sys.executable, "-m", "lvdiffusor.cli", "preflight", "llm.no_such_key=1"],
        cwd=root, capture_output=True, text=True, timeout=120, env={"PATH": "/usr/bin:/bin", "LVD_ROOT": str(root)},
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "cannot compose" in proc.stderr
