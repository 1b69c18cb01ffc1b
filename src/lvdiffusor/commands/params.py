"""`lvd params`: compose conf/ into params.yaml, or check that params.yaml is up to date.

`--write` writes only what the stages accept: every block is checked by the validator its stages
call (a missing block, a bad or unknown key is one line naming it), and params.yaml is left byte
for byte as it was on any error. No `${oc.env:...}` is ever resolved into params.yaml, stdout or
an error line: the file is tracked by git (and copied into dvc.lock), so credentials come from
the environment at run time only (`llm.api_key_env`).
"""

from __future__ import annotations

import argparse
import math
import re
from typing import Any, Callable

from lvdiffusor.config import ConfigError, TopLevel, check_top_level, compose, load_params, repo_root, to_dict, to_yaml
from lvdiffusor.errors import LvdError
from lvdiffusor.io import write_text
from lvdiffusor.quiet import import_quietly
from lvdiffusor.redact import redact_text

NAME = "params"
HELP = "compose conf/ into params.yaml (--write) or check it is current (--check)"

# The top-level keys whose null means something (conf/config.yaml); the others must hold a value.
_NULLABLE = ("shard", "ablation_seed_count")
# An interpolation that reads the environment (OmegaConf's oc.env, and the older env).
_ENV = re.compile(r"\$\{\s*(?:oc\.)?env\s*:")


def add_arguments(p: argparse.ArgumentParser) -> None:
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--write", action="store_true", help="write params.yaml")
    mode.add_argument("--check", action="store_true", help="exit 1 if params.yaml is stale")
    p.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. profile=smoke")


def block_validators() -> dict[str, Callable[[Any], Any]]:
    """Returns the validator of each block of params.yaml: the one its stages call."""
    import_quietly("lvdiffusor.sim.config")  # the sim package imports pybullet
    from lvdiffusor.detect.config import load_detector_config
    from lvdiffusor.diffusion.config import load_model_config
    from lvdiffusor.diffusion.sampler_config import load_sampler_config
    from lvdiffusor.diffusion.train import TrainConfig
    from lvdiffusor.evaluation.config import load_eval_config
    from lvdiffusor.llm.config import load_llm_config
    from lvdiffusor.sim.config import load_sim_config
    from lvdiffusor.vlm.config import load_vlm_config

    return {"vlm": load_vlm_config, "detector": load_detector_config, "llm": load_llm_config,
            "model": load_model_config, "train": TrainConfig.from_mapping, "sampler": load_sampler_config,
            "eval": load_eval_config, "sim": load_sim_config}


def _leaves(node: Any, prefix: str = ""):
    """Yields (dotted key, value) of every leaf of nested dicts and lists."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else None
    if items is None:
        yield prefix, node
        return
    for k, v in items:
        yield from _leaves(v, f"{prefix}.{k}" if prefix else str(k))


def resolved(cfg: Any) -> dict[str, Any]:
    """Returns the composed config as plain containers, interpolations resolved, after refusing
    every one that reads the environment (its value would land in a tracked file or a message)."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    for key, value in _leaves(OmegaConf.to_container(cfg, resolve=False)):
        if isinstance(value, str) and _ENV.search(value):
            raise ConfigError(f"params.yaml {key}: reads the environment (oc.env), and params.yaml is tracked by git: "
                              "give the value in conf/ or as an override; credentials come from the environment at "
                              "run time only, through the variable that llm.api_key_env names")
    try:
        return OmegaConf.to_container(cfg, resolve=True)
    except OmegaConfBaseException as err:
        first = " ".join((str(err).strip().splitlines() or [type(err).__name__])[0].split())[:200]
        raise ConfigError(f"params.yaml {getattr(err, 'full_key', None) or '(top level)'}: cannot be resolved: "
                          f"{redact_text(first)}") from None


def validate_params(params: dict[str, Any]) -> None:
    """Raises an LvdError naming the key of the first value that a stage would refuse: a missing
    block, a NaN or infinity, a bad top-level key, a bad domain, a bad block."""
    from lvdiffusor.domains import load_domain

    validators = block_validators()
    for key in ("domains", *validators, *TopLevel.model_fields):
        # null is a value of these two only (conf/config.yaml: the whole stage, all the seeds)
        if key not in params or (params[key] is None and key not in _NULLABLE):
            raise ConfigError(f"params.yaml {key}: missing, and the stages need it (conf/config.yaml composes it)")
    for key, value in _leaves(params):
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"params.yaml {key}: {value} is not a finite number")
    check_top_level(params)
    domains = params["domains"]
    if not isinstance(domains, dict) or not domains:
        raise ConfigError("params.yaml domains: must hold at least one domain block")
    for name in domains:
        load_domain(params, name)
    for name in params["domain_names"]:
        if name not in domains:
            raise ConfigError(f"params.yaml domain_names: {name!r} has no block in domains ({sorted(domains)})")
    for key, validate in validators.items():
        validate(params[key])


def run(args: argparse.Namespace) -> int:
    root = repo_root()
    try:
        composed = compose(args.overrides)
        values = resolved(composed)
        if args.write:
            validate_params(values)
    except LvdError as err:  # the overrides may hold a URL with credentials: never shown
        raise ConfigError(redact_text(str(err))) from None
    if args.write:
        write_text(root / "params.yaml", to_yaml(composed))
        print(f"wrote {root / 'params.yaml'}")
        return 0
    if args.check:
        current = to_dict(load_params(root / "params.yaml"))
        if current != values:
            raise ConfigError("params.yaml is stale: run `lvd params --write` and commit it")
        print("params.yaml is current")
        return 0
    print(to_yaml(composed), end="")
    return 0
