"""Every option of every config group composes into params that the stages accept: conf/ is the one
home of the values, so each of its files must stand on its own (lightning-hydra-template's habit)."""

from __future__ import annotations

from pathlib import Path

import pytest

from lvdiffusor.commands.params import validate_params
from lvdiffusor.config import compose, to_dict

CONF = Path(__file__).resolve().parents[1] / "conf"
# The groups chosen in conf/config.yaml's defaults, as an override names them (domain and scenario
# files are composed through the domains of every run).
GROUPS = {"vlm": "vlm", "detector": "detector", "llm": "llm", "model": "model", "train": "train",
          "sampler": "sampler", "sampler/guidance": "sampler/guidance", "eval": "eval",
          "sim": "sim", "joint": "joint", "profile": "profile", "experiment": "experiment"}


def _options() -> list[tuple[str, str]]:
    out = []
    for folder, key in GROUPS.items():
        for f in sorted((CONF / folder).glob("*.yaml")):
            if not f.stem.startswith("_"):
                out.append((key, f.stem))
    return out


def test_every_group_of_conf_is_covered():
    chosen = {p.name for p in CONF.iterdir() if p.is_dir()} - {"domain", "scenario"}
    assert chosen <= {g.split("/")[0] for g in GROUPS}


@pytest.mark.parametrize("key, option", _options(), ids=[f"{k}={o}" for k, o in _options()])
def test_each_option_composes_and_validates(key, option):
    params = to_dict(compose([f"{key}={option}"]))
    validate_params(params)  # raises ConfigError naming the key of a bad value
