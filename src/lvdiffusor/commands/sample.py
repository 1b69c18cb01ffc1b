"""`lvd sample`: goal layouts from the trained model of a domain (DESIGN.md section 5).

    lvd sample --domain D --input scenes.json --num-samples K --output out.json
               [--seed S] [--solver NAME] [--model PATH] [--allow-unfinished]

Input `{"scenes": [{"id": "s1", "objects": [{"category", "width", "height", "x"?, "y"?, "yaw"?}]}]}`;
output `{"scenes": [{"id": "s1", "samples": [[{"category", "x", "y", "yaw"}, ...], ...]}]}`, objects in
input order, K samples per scene, written atomically. A model with an orientation (model.orientation
embedded or wrapped) gives each goal its own `yaw` (radians, modulo the object's symmetry: 0 for a
round one); a position-only model keeps each object's input yaw (0 where the input gives none).
The default model is where `dvc repro` puts it (models/D/full/seed0.pt). `--model` may name a
joint model (models/joint/all/seedS.pt, stage `joint`: one model for many functions), which draws
under D's function; a scene with an object of another scenario (a plate on an office desk) is refused
in one line. Bad input exits non-zero with one line naming the scene and field.
The checkpoint of a training that has not ended (a killed `lvd train`) is refused in one line
naming the `lvd train --resume` that finishes it; --allow-unfinished samples from it all the same,
with a warning line on stderr.

K is at most MAX_SAMPLES per scene, and the layouts are drawn and written BATCH_LAYOUTS at a
time, so memory stays bounded however many scenes the file holds; the input is read up to
scenefile.MAX_INPUT_BYTES. `--output -` writes the samples to standard output (the summary line
then goes to stderr); an --output that is one of the inputs is refused before any work.

A scene's objects must fit on the workspace together, not only one by one: each scene is put
through the packing that `lvd execute` arranges a scene with (sim.arrange.cluttered_arrangement,
params.yaml's sim.arrangement), which refuses one that does not fit, so that no scene gets goals
that can only overlap. It needs the domain and the `sim` block of params.yaml, and is left out
without them (an installed package without params.yaml, a sampler-only params file).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lvdiffusor.errors import MAX_SEED, LvdError, check_seed, quote_id, quote_names
from lvdiffusor.io import is_stdout, same_file
from lvdiffusor.names import FULL
from lvdiffusor.scenefile import MAX_INPUT_TEXT, InputError, read_scenes

NAME = "sample"
HELP = ("goal layouts for scenes from a domain's trained diffusion model (positions and yaws; a position-only "
        "model keeps each object's input yaw, 0 when the input gives none)")
MAX_SAMPLES = 10_000
# Layouts solved in one call: a few MB of solver state, and enough for the network's batching.
BATCH_LAYOUTS = 10_000


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--domain", required=True, help="e.g. dinner_vanilla")
    p.add_argument("--input", required=True, type=Path, help=f"scene JSON file (at most {MAX_INPUT_TEXT})")
    p.add_argument("--num-samples", type=int, default=1, metavar="K",
                   help=f"goal layouts per scene (1 to {MAX_SAMPLES:,})")
    p.add_argument("--output", required=True, type=Path, help="samples JSON file to write ('-': standard output)")
    p.add_argument("--seed", type=int, default=0, help="0 to 2**63 - 1")
    p.add_argument("--solver", default=None, help="rk45, euler, heun, dpm2 (default: params.yaml sampler)")
    p.add_argument("--model", type=Path, default=None, help="model file (default: models/D/full/seed0.pt; a joint model, "
                        "models/joint/all/seedS.pt, draws under D's function)")
    p.add_argument("--allow-unfinished", action="store_true",
                   help="sample from the checkpoint of a training that has not ended (a killed lvd train)")
    p.add_argument("--params", type=Path, default=None, help="params file (default: params.yaml)")


ALLOW_UNFINISHED = "--allow-unfinished"


def allow_hint(err: LvdError) -> LvdError:
    """Returns the refusal of an unfinished checkpoint with the flag that overrides it appended."""
    return type(err)(f"{err}, or pass {ALLOW_UNFINISHED}")


def warn_unfinished(command: str, model_path: Path, marker) -> None:
    """Prints on stderr the one warning line of an unfinished checkpoint used under --allow-unfinished."""
    from lvdiffusor.diffusion.model import unfinished_note

    print(f"lvd {command}: warning: {model_path}: {unfinished_note(marker)}; its goals come from a model "
          "not trained to its end", file=sys.stderr)


def _solver(args: argparse.Namespace) -> tuple[str, dict[str, Any]]:
    """Returns the solver name and options: params.yaml's sampler, or --solver with its defaults."""
    from lvdiffusor.config import ConfigError, compose_group, load_params, to_dict
    from lvdiffusor.diffusion.sampler_config import SHARED_SAMPLER_KEYS

    try:
        sampler = to_dict(load_params(args.params).get("sampler")) or {}
    except ConfigError:
        if args.params is not None:
            raise
        sampler = {}
    name = args.solver or sampler.get("name")
    if not name:
        raise LvdError("no sampler: the params file has no `sampler` block (conf/sampler); pass --solver NAME")
    if sampler.get("name") == name:
        return name, {k: v for k, v in sampler.items() if k != "name"}
    # Another solver: its own settings from conf/sampler/NAME.yaml, and params.yaml's settings that
    # every solver shares (the guidance, the threads, the temperature), so that `--solver rk45`
    # samples as guided, on as many threads, as the configured solver does.
    options = {k: v for k, v in compose_group("sampler", name, what="solver").items() if k != "name"}
    options.update({k: sampler[k] for k in SHARED_SAMPLER_KEYS if k in sampler})
    return name, options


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
    check_seed(args.seed)
    for flag, given in (("--input", args.input), ("--model", args.model), ("--params", args.params)):
        if given is not None and same_file(args.output, given):
            raise InputError(f"--output {args.output} is the {flag} file; write the samples elsewhere")


def _params_domain(args: argparse.Namespace):
    """Returns (params, domain) of --domain from params.yaml, or (params, None) where the
    params hold no such domain but --model names the model to use (or hold no `domains` at
    all, as a sampler-only params file), and (None, None) without a params.yaml.

    Without --model the model file is found by the domain's name, so a domain params.yaml lacks
    is refused naming those it has (not as a model file that is not found).
    """
    from lvdiffusor.config import ConfigError, load_params
    from lvdiffusor.domains import load_domain

    try:
        params = load_params(args.params)
    except ConfigError:
        if args.params is not None:
            raise
        return None, None
    if args.domain not in (params.get("domains") or {}) and (args.model is not None or not params.get("domains")):
        return params, None
    return params, load_domain(params, args.domain)


def _cluttered_arrangement():
    """Returns sim.arrange.cluttered_arrangement and its ArrangementError, imported with the
    line pybullet's C code prints on stderr at import ("pybullet build time: ...") dropped: it
    would be a second line beside `lvd sample`'s one, and this command runs no simulation."""
    from lvdiffusor.quiet import import_quietly

    import_quietly("lvdiffusor.sim.arrange")
    from lvdiffusor.sim.arrange import ArrangementError, cluttered_arrangement

    return cluttered_arrangement, ArrangementError


def _check_fit(scenes: Sequence, params, domain, seed: int, path: Path) -> None:
    """Raises InputError naming the first scene whose objects do not fit on the workspace
    together: the check `lvd execute` makes of them (its initial poses where they are given and
    keep to the table without overlapping, else its seeded packing, seeded as execute seeds it)."""
    arrange, ArrangementError = _cluttered_arrangement()
    from lvdiffusor.sim.config import load_sim_config
    from lvdiffusor.sim.episode import InitialPoseError, check_initial

    cfg = load_sim_config(params["sim"]).arrangement
    for k, scene in enumerate(scenes):
        if all(o.has_pose for o in scene.objects):
            try:
                check_initial(domain, scene)
                continue  # where they stand, they already fit together
            except InitialPoseError:
                pass
        try:
            arrange(scene, domain, cfg, np.random.default_rng([seed, k]))
        except ArrangementError:
            raise InputError(
                f"{path}: scene {quote_id(scene.id)}: its {len(scene)} objects do not fit together on the "
                f"{domain.ws.width:g} m x {domain.ws.height:g} m workspace of {domain.name} (each fits "
                "alone); their goals could only overlap") from None


def _bound(model, model_path: Path, domain, name: str):
    """Returns a joint model (models/joint/...) bound to domain `name`'s function: the domain of
    params.yaml where it has one (a function the model never trained on composes, if it knows its
    parts), else the model file's own record of a domain it trained on."""
    try:
        return model.for_domain(domain) if domain is not None else model.for_trained(name)
    except LvdError as err:
        raise InputError(f"{model_path}: {err}") from None


def run(args: argparse.Namespace) -> int:
    from lvdiffusor.config import repo_root
    from lvdiffusor.diffusion import get_solver
    from lvdiffusor.diffusion.model import UnfinishedModelError, load_model
    from lvdiffusor.io import write_json_items
    from lvdiffusor.paths import Paths

    _check_arguments(args)
    name, options = _solver(args)
    get_solver(name)  # an unknown name fails before the model loads
    params, domain = _params_domain(args)
    scenes = read_scenes(args.input)
    model_path = args.model or Paths(repo_root(), args.domain).model(FULL)
    try:
        model = load_model(model_path, allow_unfinished=args.allow_unfinished)
    except UnfinishedModelError as err:
        raise allow_hint(err) from None
    if model.joint:
        model = _bound(model, model_path, domain, args.domain)
    elif model.domain != args.domain:
        raise InputError(f"{model_path}: is a model of domain {model.domain!r}, not {args.domain!r}")
    if model.unfinished is not None:
        warn_unfinished(NAME, model_path, model.unfinished)
    # Every scene is checked before the first layout is drawn: a bad one late in the file
    # must not cost the work on the others.
    try:
        model.encode(scenes)
    except LvdError as err:  # the model's checks name a scene and a category as they are
        raise InputError(quote_names(str(err), _names(scenes))) from None
    if domain is not None and params.get("sim") is not None:
        _check_fit(scenes, params, domain, args.seed, args.input)
    nfe = 0

    def entries() -> Iterator[dict]:
        nonlocal nfe
        for group, goals in _draw_in_batches(model, scenes, args.num_samples, name, options, args.seed):
            nfe += goals.nfe
            for scene, xy, yaws in zip(group, goals.positions, goals.yaws):
                yield {"id": scene.id, "samples": [
                    [{"category": o.category, "x": round(float(p[0]), 6), "y": round(float(p[1]), 6),
                      "yaw": round(float(t), 6)}
                     for o, p, t in zip(scene.objects, layout, turns)]
                    for layout, turns in zip(xy, yaws)]}

    try:
        write_json_items(args.output, "scenes", entries())
    except FloatingPointError as err:  # a model whose numbers overflow: nothing is written
        raise LvdError(f"{model_path}: {err}") from None
    print(f"lvd sample: {len(scenes)} scenes x {args.num_samples} samples from {model_path} "
          f"({name}, {nfe} network evaluations) -> {args.output}",
          file=sys.stderr if is_stdout(args.output) else sys.stdout)
    return 0


def _names(scenes: Sequence) -> Iterator[str]:
    """Yields the scene ids and categories of `scenes`, the user's names a message may hold."""
    for scene in scenes:
        yield scene.id
        yield from scene.categories
