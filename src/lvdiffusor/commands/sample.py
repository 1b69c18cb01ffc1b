"""`lvd sample`: goal layouts from the trained model of a domain (DESIGN.md section 5).

    lvd sample --domain D --input scenes.json --num-samples K --output out.json
               [--seed S] [--solver NAME] [--model PATH]

Input `{"scenes": [{"id": "s1", "objects": [{"category", "width", "height", "x"?, "y"?}]}]}`;
output `{"scenes": [{"id": "s1", "samples": [[{"category", "x", "y"}, ...], ...]}]}`, objects in
input order, K samples per scene, written atomically. The default model is where `dvc repro`
puts it (models/D/full.pt). Bad input exits non-zero with one line naming the scene and field.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from lvdiffusor.scenefile import InputError, read_scenes

NAME = "sample"
HELP = "goal layouts for scenes from a domain's trained diffusion model"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--domain", required=True, help="e.g. dinner_vanilla")
    p.add_argument("--input", required=True, type=Path, help="scene JSON file")
    p.add_argument("--num-samples", type=int, default=1, metavar="K", help="goal layouts per scene")
    p.add_argument("--output", required=True, type=Path, help="samples JSON file to write")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--solver", default=None, help="rk45, euler, heun, dpm2 (default: params.yaml sampler)")
    p.add_argument("--model", type=Path, default=None, help="model file (default: models/D/full.pt)")
    p.add_argument("--params", type=Path, default=None, help="params file (default: params.yaml)")


def _solver(args: argparse.Namespace) -> tuple[str, dict[str, Any]]:
    """Returns the solver name and options: params.yaml's sampler, or --solver with its defaults."""
    from lvdiffusor.config import ConfigError, load_params, to_dict

    try:
        sampler = to_dict(load_params(args.params).get("sampler")) or {}
    except ConfigError:
        if args.params is not None:
            raise
        sampler = {}
    name = args.solver or sampler.get("name", "heun")
    options = {k: v for k, v in sampler.items() if k != "name"} if sampler.get("name") == name else {}
    return name, options


def run(args: argparse.Namespace) -> int:
    from lvdiffusor.config import repo_root
    from lvdiffusor.diffusion import draw_goals, get_solver, load_model
    from lvdiffusor.io import write_json
    from lvdiffusor.pipeline import Paths

    if args.num_samples < 1:
        raise InputError(f"--num-samples must be at least 1, got {args.num_samples}")
    name, options = _solver(args)
    get_solver(name)  # an unknown name fails before the model loads
    scenes = read_scenes(args.input)
    model_path = args.model or Paths(repo_root(), args.domain).model("full")
    model = load_model(model_path)
    if model.domain != args.domain:
        raise InputError(f"{model_path}: is a model of domain {model.domain!r}, not {args.domain!r}")
    goals = draw_goals(model, scenes, args.num_samples, name, options, args.seed)
    out = {"scenes": [
        {"id": s.id, "samples": [
            [{"category": o.category, "x": round(float(p[0]), 6), "y": round(float(p[1]), 6)}
             for o, p in zip(s.objects, layout)]
            for layout in xy]}
        for s, xy in zip(scenes, goals.positions)
    ]}
    write_json(args.output, out)
    print(f"lvd sample: {len(scenes)} scenes x {args.num_samples} samples from {model_path} "
          f"({name}, {goals.nfe} network evaluations) -> {args.output}")
    return 0
