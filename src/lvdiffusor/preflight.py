"""Preflight for the real large-model backends: before any work, name every missing piece.

The embedded defaults (procedural VLM, pixel detector, rules reasoner) need nothing. The real
ones need a package, weights in the local cache, a GPU, an API key in the environment, or a
reachable endpoint; `check` lists what is missing, one line each, without loading any model.
"""

from __future__ import annotations

import importlib.util
import os
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path
from typing import Callable, Mapping

from lvdiffusor.errors import LvdError
from lvdiffusor.redact import redact_url

EMBEDDED = {"vlm": "procedural", "detector": "pixels", "llm": "rules"}


class PreflightError(LvdError):
    """Some real backend cannot run here; the message names each missing piece."""


def _hub_cache() -> Path:
    if os.environ.get("HF_HUB_CACHE"):
        return Path(os.environ["HF_HUB_CACHE"])
    home = Path(os.environ.get("HF_HOME", Path.home() / ".cache" / "huggingface"))
    return home / "hub"


def weights_present(model_id: str, local_path: str | None) -> bool:
    """Returns whether the weights are in `local_path` or in the local Hugging Face hub cache."""
    if local_path:
        return Path(local_path).expanduser().is_dir()
    snapshots = _hub_cache() / f"models--{model_id.replace('/', '--')}" / "snapshots"
    return snapshots.is_dir() and any(snapshots.iterdir())


def _package(name: str) -> list[str]:
    return [] if importlib.util.find_spec(name) else [f"package {name!r} is not installed (pip install 'lvdiffusor[models]')"]


def _weights(group: str, cfg: Mapping) -> list[str]:
    if weights_present(cfg["model"], cfg.get("local_path")):
        return []
    where = cfg.get("local_path") or f"{_hub_cache()}/models--{cfg['model'].replace('/', '--')}"
    return [f"{group}: weights of {cfg['model']} not found at {where}"]


def _gpu(group: str) -> list[str]:
    try:
        import torch

        if torch.cuda.is_available():
            return []
    except ImportError:
        pass
    return [f"{group}: no CUDA GPU is visible (torch.cuda.is_available() is False)"]


def _is_local(url: str) -> bool:
    try:
        host = urllib.parse.urlsplit(url).hostname or ""
    except ValueError:  # an unbalanced "[": no host at all, so not a local one
        return False
    return host in ("localhost", "::1") or host.startswith("127.")


def endpoint_reachable(base_url: str, timeout: float = 3.0) -> bool:
    """Returns whether an HTTP server answers at base_url/models (any status counts)."""
    try:
        # Without the userinfo, which urllib would take for part of the host: any answer will do.
        parts = urllib.parse.urlsplit(base_url)
        url = urllib.parse.urlunsplit(parts._replace(netloc=parts.netloc.rpartition("@")[2]))
        urllib.request.urlopen(url.rstrip("/") + "/models", timeout=timeout)
    except urllib.error.HTTPError:
        return True  # it answered, if only to refuse
    except (urllib.error.URLError, OSError, ValueError):
        return False
    return True


def _check_vlm(cfg: Mapping) -> list[str]:
    return _package("diffusers") + _weights("vlm", cfg) + _gpu("vlm")


def _check_detector(cfg: Mapping) -> list[str]:
    return _package("transformers") + _weights("detector", cfg)


def _check_llm(cfg: Mapping) -> list[str]:
    missing = _package("openai")
    env = cfg.get("api_key_env")
    if env and not os.environ.get(env) and not _is_local(cfg["base_url"]):
        missing.append(f"llm: environment variable {env} (the API key) is not set")
    if not endpoint_reachable(cfg["base_url"]):
        missing.append(f"llm: endpoint {redact_url(cfg['base_url'])} is not reachable")
    return missing


CHECKS: dict[str, Callable[[Mapping], list[str]]] = {
    "vlm": _check_vlm,
    "detector": _check_detector,
    "llm": _check_llm,
}


def check(params: Mapping, groups: tuple[str, ...] = ("vlm", "detector", "llm")) -> list[str]:
    """Returns one line per missing piece of the configured real backends (empty: all set)."""
    missing: list[str] = []
    for group in groups:
        cfg = params[group]
        if cfg["name"] != EMBEDDED[group]:
            missing += CHECKS[group](cfg)
    return missing


def require(params: Mapping, groups: tuple[str, ...] = ("vlm", "detector", "llm")) -> None:
    """Raises PreflightError naming every missing piece, before any work starts."""
    missing = check(params, groups)
    if missing:
        raise PreflightError("preflight failed: " + "; ".join(missing))
