"""`lvd sample`: goal layouts from the trained model of a domain (DESIGN.md section 5).

    lvd sample --domain D --input scenes.json --num-samples K --output out.json
               [--seed S] [--solver NAME] [--model PATH]

Input `{"scenes": [{"id": "s1", "objects": [{"category", "width", "height", "x"?, "y"?}]}]}`;
output `{"scenes": [{"id": "s1", "samples": [[{"category", "x", "y"}, ...], ...]}]}`, objects in
input order, K samples per scene, written atomically. The default model is where `dvc repro`
puts it (models/D/full/seed0.pt). Bad input exits non-zero with one line naming the scene and field.

K is at most MAX_SAMPLES per scene, and the layouts are drawn and written BATCH_LAYOUTS at a
time, so memory stays bounded however many scenes the file holds.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lvdiffusor.errors import LvdError
from lvdiffusor.scenefile import InputError, read_scenes

NAME = "sample"
HELP = "goal layouts for scenes from a domain's trained diffusion model"
MAX_SAMPLES = 10_000
# Layouts solved in one call: a few MB of solver state, and enough for the network's batching.
BATCH_LAYOUTS = 10_000
MAX_SEED = 2**63 - 1  # torch's generator takes a signed 64-bit seed


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--domain", required=True, help="e.g. dinner_vanilla")
    p.add_argument("--input", required=True, type=Path, help="scene JSON file")
    p.add_argument("--num-samples", type=int, default=1, metavar="K",
                   help=f"goal layouts per scene (1 to {MAX_SAMPLES:,})")
    p.add_argument("--output", required=True, type=Path, help="samples JSON file to write")
    p.add_argument("--seed", type=int, default=0, help="0 to 2**63 - 1")
    p.add_argument("--solver", default=None, help="rk45, euler, heun, dpm2 (default: params.yaml sampler)")
    p.add_argument("--model", type=Path, default=None, help="model file (default: models/D/full/seed0.pt)")
    p.add_argument("--params", type=Path, default=None, help="params file (default: params.yaml)")


def _solver(args: argparse.Namespace) -> tuple[str, dict[str, Any]]:
    """Returns the solver name and options: params.yaml's sampler, or --solver with its defaults."""
    from lvdiffusor.config import ConfigError, load_params, to_dict
    from lvdiffusor.diffusion.sampler_config import SHARED_SAMPLER_KEYS

    try:
        sampler = to_dict(load_params(args.params).get("sampler")) or {}
    except ConfigError:
        if args.params is not None:
            raise
        sampler = {}
    name = args.solver or sampler.get("name", "heun")
    if sampler.get("name") == name:
        return name, {k: v for k, v in sampler.items() if k != "name"}
    # Another solver: its own settings from conf/sampler/NAME.yaml, and params.yaml's settings that
    # every solver shares (the guidance, the threads, the temperature). Dropping them made
    # `--solver rk45` unguided, and on torch's default threads it took 106 s under load against
    # 39 s with one.
    options = {k: v for k, v in _sampler_group(name).items() if k != "name"}
    options.update({k: sampler[k] for k in SHARED_SAMPLER_KEYS if k in sampler})
    return name, options


def _sampler_group(name: str) -> dict[str, Any]:
    """Returns conf/sampler/NAME.yaml composed alone (with its own defaults, the threads), not the
    whole config: a tenth of the time, which `lvd sample --solver` paid on every call. Empty where
    there is no conf/ (an installed package) or no such solver, which the sampler then names."""
    from lvdiffusor.config import ConfigError, compose, repo_root, to_dict

    conf = repo_root() / "conf"
    if not name.isidentifier() or not (conf / "sampler" / f"{name}.yaml").is_file():
        return {}
    try:
        return to_dict(compose([f"+sampler={name}"], conf, config_name=None)["sampler"])
    except ConfigError:
        return {}


def _batch_seed(seed: int, batch: int) -> int:
    """Returns the seed of batch `batch`: `seed` itself for the first, so one batch is one call."""
    if batch == 0:
        return seed
    hi, lo = np.random.SeedSequence([seed, batch]).generate_state(2, dtype=np.uint32)
    return (int(hi) << 32 | int(lo)) & MAX_SEED


def _draw_in_batches(model, scenes: Sequence, k: int, solver: str, options: dict, seed: int) -> Iterator[tuple]:
    """Yields (scenes, GoalSamples) for consecutive groups of at most BATCH_LAYOUTS layouts."""
    from lvdiffusor.diffusion import draw_goals

    per_batch = max(1, BATCH_LAYOUTS // k)
    for b, start in enumerate(range(0, len(scenes), per_batch)):
        group = scenes[start:start + per_batch]
        yield group, draw_goals(model, group, k, solver, options, _batch_seed(seed, b))


def _check_arguments(args: argparse.Namespace) -> None:
    if not 1 <= args.num_samples <= MAX_SAMPLES:
        raise InputError(f"--num-samples must be 1 to {MAX_SAMPLES:,}, got {args.num_samples}")
    if not 0 <= args.seed <= MAX_SEED:
        raise InputError(f"--seed must be 0 to 2**63 - 1, got {args.seed}")


def run(args: argparse.Namespace) -> int:
    from lvdiffusor.config import repo_root
    from lvdiffusor.diffusion import get_solver, load_model
    from lvdiffusor.io import write_json_items
    from lvdiffusor.pipeline import Paths

    _check_arguments(args)
    name, options = _solver(args)
    get_solver(name)  # an unknown name fails before the model loads
    scenes = read_scenes(args.input)
    model_path = args.model or Paths(repo_root(), args.domain).model("full")
    model = load_model(model_path)
    if model.domain != args.domain:
        raise InputError(f"{model_path}: is a model of domain {model.domain!r}, not {args.domain!r}")
    # Every scene is checked before the first layout is drawn: a bad one late in the file
    # must not cost the work on the others.
    model.encode(scenes)
    nfe = 0

    def entries() -> Iterator[dict]:
        nonlocal nfe
        for group, goals in _draw_in_batches(model, scenes, args.num_samples, name, options, args.seed):
            nfe += goals.nfe
            for scene, xy in zip(group, goals.positions):
                yield {"id": scene.id, "samples": [
                    [{"category": o.category, "x": round(float(p[0]), 6), "y": round(float(p[1]), 6)}
                     for o, p in zip(scene.objects, layout)]
                    for layout in xy]}

    try:
        write_json_items(args.output, "scenes", entries())
    except FloatingPointError as err:  # a model whose numbers overflow: nothing is written
        raise LvdError(f"{model_path}: {err}") from None
    print(f"lvd sample: {len(scenes)} scenes x {args.num_samples} samples from {model_path} "
          f"({name}, {nfe} network evaluations) -> {args.output}")
    return 0
