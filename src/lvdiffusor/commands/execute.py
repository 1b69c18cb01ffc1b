"""`lvd execute`: carries out goal layouts of the trained model with the simulated arm.

Input is DESIGN.md section 5's scene file; x, y are the initial poses (when absent, a seeded
cluttered arrangement). Goals come from the domain's `full` model. Prints one line per scene
and writes the measured result (--output) as JSON; `--output -` writes it to standard output
(the per-scene lines then go to stderr). The --seed range, an --output that is one of the
inputs and a model of another domain are refused before anything runs, and so is the checkpoint
of a training that has not ended (a killed `lvd train`), in one line naming the `lvd train
--resume` that finishes it, unless --allow-unfinished (then with a warning line on stderr).
Scene ids and categories are shown through errors.quote_id.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from lvdiffusor.config import load_params, repo_root, to_dict
from lvdiffusor.domains import Domain, load_domain
from lvdiffusor.errors import LvdError, check_seed, quote_id, quote_names
from lvdiffusor.io import is_stdout, same_file, write_json
from lvdiffusor.names import FULL
from lvdiffusor.paths import Paths
from lvdiffusor.scene import Scene
from lvdiffusor.scenefile import MAX_INPUT_TEXT, shown_value
from lvdiffusor.scenefile import read_scenes as read_scene_file

NAME = "execute"
HELP = "execute the model's goal layouts for your scenes in pybullet (Algorithm 1)"


class SceneFileError(LvdError, ValueError):
    """A scene file is unreadable or one of its scenes is malformed."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--domain", required=True, help="e.g. dinner_vanilla")
    p.add_argument("--input", required=True, type=Path,
                   help=f"scenes.json (DESIGN.md section 5; at most {MAX_INPUT_TEXT})")
    p.add_argument("--output", type=Path, default=None,
                   help="result JSON ('-': standard output; default: print only)")
    p.add_argument("--model", type=Path, default=None, help="model file (default: models/D/full/seed0.pt)")
    p.add_argument("--allow-unfinished", action="store_true",
                   help="take goals from the checkpoint of a training that has not ended (a killed lvd train)")
    p.add_argument("--gui", action="store_true", help="show pybullet's window (needs a display)")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of goals and arrangements, 0 to 2**63 - 1 (default: params seed)")
    p.add_argument("--params", type=Path, default=None, help="params file (default: params.yaml)")


def read_scenes(path: Path, domain: Domain) -> list[Scene]:
    """Returns the scenes of a scene file (the reader of `lvd sample`, DESIGN.md section 5),
    checked against the domain; raises an LvdError naming the scene and field."""
    scenes = read_scene_file(Path(path))
    for scene in scenes:
        where = f"{path}: scene {quote_id(scene.id)}"
        if len(scene) > domain.max_objects:
            raise SceneFileError(f"{where}: {len(scene)} objects, at most {domain.max_objects} in {domain.name}")
        for k, o in enumerate(scene.objects):
            if o.category not in domain.vocabulary:
                raise SceneFileError(f"{where}: object {k}: category {shown_value(o.category)} is not in the "
                                     f"vocabulary of {domain.name}")
    return scenes


def _check_display(gui: bool) -> None:
    if gui and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise LvdError("--gui needs a display, and none is set (DISPLAY is empty); run without --gui")


def _check_arguments(args: argparse.Namespace) -> None:
    """Refuses, before any work, a --seed out of range and an --output that is one of the inputs."""
    if args.seed is not None:
        check_seed(args.seed)
    if args.output is not None:
        for flag, given in (("--input", args.input), ("--model", args.model), ("--params", args.params)):
            if given is not None and same_file(args.output, given):
                raise LvdError(f"--output {args.output} is the {flag} file; write the result elsewhere")


def _check_model(model_path: Path, domain: Domain, allow_unfinished: bool) -> None:
    """Refuses a model of another domain by name (its vocabulary would be reported instead), and
    an unfinished checkpoint unless `allow_unfinished` (then warns of it on stderr)."""
    from lvdiffusor.commands.sample import allow_hint, warn_unfinished
    from lvdiffusor.diffusion.model import UnfinishedModelError, check_finished, read_model_file, unfinished_of

    rec = read_model_file(model_path)
    trained_for = rec["domain"]
    if trained_for != domain.name:
        raise LvdError(f"{model_path}: is a model of domain {shown_value(trained_for)}, not {domain.name!r}")
    if not allow_unfinished:
        try:
            check_finished(rec, model_path)
        except UnfinishedModelError as err:
            raise allow_hint(err) from None
    elif (marker := unfinished_of(rec)) is not None:
        warn_unfinished(NAME, model_path, marker)


def run(args: argparse.Namespace) -> int:
    from lvdiffusor.jobs.execute import execute_model
    from lvdiffusor.sim import load_sim_config, summarize

    _check_arguments(args)
    _check_display(args.gui)
    params = load_params(args.params)
    domain = load_domain(params, args.domain)
    cfg = load_sim_config(params["sim"])
    seed = int(params["seed"]) if args.seed is None else args.seed
    scenes = read_scenes(args.input, domain)
    model_path = args.model or Paths(repo_root(), domain.name).model(FULL)
    if not Path(model_path).exists():
        raise LvdError(f"{model_path}: no trained model; run `dvc repro train` or pass --model")
    _check_model(Path(model_path), domain, args.allow_unfinished)
    # strict: a scene of the user's own that cannot start stops the run before anything runs.
    try:
        results = execute_model(Path(model_path), domain, scenes, to_dict(params["sampler"]), cfg, seed,
                                strict=True, gui=args.gui, allow_unfinished=args.allow_unfinished).results
    except LvdError as err:  # the model's and the simulator's checks name a scene as it is
        names = [n for s in scenes for n in (s.id, *s.categories)]
        raise LvdError(quote_names(str(err), names)) from None
    out = sys.stderr if is_stdout(args.output) else sys.stdout  # stdout holds the JSON then
    for r in results:
        bad = [f"{o.category}: {o.reason}" for o in r.objects if not o.success]
        print(f"{quote_id(r.scene_id)}: {sum(o.success for o in r.objects)}/{len(r.objects)} objects within "
              f"{100 * cfg.success_tolerance:.0f} cm and {cfg.success_yaw_tolerance_deg:g} degrees"
              + (f" (failed: {', '.join(bad)})" if bad else ""), file=out)
    if args.output:
        summary = summarize(results)
        summary.pop("per_scene")
        write_json(args.output, {"scenes": [r.to_dict() for r in results], "summary": summary})
        print(f"wrote {args.output}", file=out)
    return 0
