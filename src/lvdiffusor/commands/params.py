"""`lvd params`: compose conf/ into params.yaml, or check that params.yaml is up to date."""

from __future__ import annotations

import argparse

from lvdiffusor.config import ConfigError, compose, load_params, repo_root, to_dict, to_yaml
from lvdiffusor.io import write_text

NAME = "params"
HELP = "compose conf/ into params.yaml (--write) or check it is current (--check)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--write", action="store_true", help="write params.yaml")
    mode.add_argument("--check", action="store_true", help="exit 1 if params.yaml is stale")
    p.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. profile=smoke")


def run(args: argparse.Namespace) -> int:
    root = repo_root()
    composed = compose(args.overrides)
    if args.write:
        write_text(root / "params.yaml", to_yaml(composed))
        print(f"wrote {root / 'params.yaml'}")
        return 0
    if args.check:
        current = to_dict(load_params(root / "params.yaml"))
        if current != to_dict(composed):
            raise ConfigError("params.yaml is stale: run `lvd params --write` and commit it")
        print("params.yaml is current")
        return 0
    print(to_yaml(composed), end="")
    return 0
