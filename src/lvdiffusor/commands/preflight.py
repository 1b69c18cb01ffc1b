"""`lvd preflight`: checks that the configured real backends can run here, before any work."""

from __future__ import annotations

import argparse

from lvdiffusor import preflight
from lvdiffusor.config import compose, load_params, to_dict

NAME = "preflight"
HELP = "check packages, weights, GPU, API key and endpoint of the configured backends"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. vlm=sdxl llm=openai (default: params.yaml)")


def run(args: argparse.Namespace) -> int:
    params = to_dict(compose(args.overrides) if args.overrides else load_params())
    for group in ("vlm", "detector", "llm"):
        print(f"{group}: {params[group]['name']}")
    preflight.require(params)
    print("preflight ok")
    return 0
