"""`lvd render --domain D --input FILE --output out.png`: draws layouts top-down to a PNG.

FILE is one of (DESIGN.md section 5 and 4):
- a scene file, `{"scenes": [{"id", "objects": [{category, width, height, x, y}]}]}`;
- a samples file, `{"scenes": [{"id", "samples": [[{category, x, y}, ...], ...]}]}`: the K
  samples of a scene side by side, one row per scene. Samples carry no sizes, so they come from
  `--scenes` (the file given to `lvd sample`) when given, else from the middle of the domain's
  size range, which the title then says;
- a parquet layout table (LAYOUT_SCHEMA), such as a dataset variant.

`--output -` writes the PNG to standard output (the notes then go to stderr). A JSON input is
read up to scenefile.MAX_INPUT_BYTES; the grid stays within render.MAX_PANELS panels and
render.MAX_SIDE_PX pixels a side (--max scenes, and as many samples of each as fit in a row,
with a note saying what was left out); an object whose box lies more than render.MAX_REACH_M
beyond the workspace is refused with one line naming the file, the scene, the object and the
field. Scene ids are shown through errors.quote_id.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from lvdiffusor.config import load_params
from lvdiffusor.data import LAYOUT_SCHEMA, check_finite, frame_to_scenes, read_table
from lvdiffusor.domains import Domain, load_domain
from lvdiffusor.errors import LvdError, quote_id
from lvdiffusor.io import is_stdout, same_file
from lvdiffusor.render import MAX_PANELS, MAX_SIDE_PX, grid_limits, render_grid, undrawable_field
from lvdiffusor.scene import Scene, SceneObject
from lvdiffusor.scenefile import MAX_INPUT_TEXT, read_json, shown_value

DEFAULT_MAX = 64
NAME = "render"
HELP = "draw layouts (a scene file, samples, or a parquet table) top-down to a PNG"


class InputError(LvdError, ValueError):
    """The file to draw is unreadable or malformed."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--domain", required=True, help="e.g. dinner_lefthanded")
    p.add_argument("--input", required=True, type=Path,
                   help=f"scene JSON, samples JSON (at most {MAX_INPUT_TEXT}) or parquet")
    p.add_argument("--output", required=True, type=Path, help="PNG to write ('-': standard output)")
    p.add_argument("--scene", nargs="+", default=None, metavar="ID", help="draw only these scenes")
    p.add_argument("--max", type=int, default=DEFAULT_MAX, metavar="N",
                   help=f"draw at most N scenes (default {DEFAULT_MAX}: a whole dataset is too big for one PNG)")
    p.add_argument("--scenes", type=Path, default=None, dest="sizes_from",
                   help="scene file giving the sizes of a samples file's objects")
    p.add_argument("--ncols", type=int, default=4,
                   help=f"panels per row (scene files, tables); a PNG holds at most {MAX_PANELS} panels, "
                        f"{MAX_SIDE_PX:,} px a side")
    p.add_argument("--params", type=Path, default=None, help="params file (default: params.yaml)")


def _number(value: Any, where: str, field: str, required: bool = True) -> float:
    """Returns `value` as a finite float, or raises InputError naming where it is."""
    if value is None:
        if required:
            raise InputError(f"{where}: missing field {field!r}")
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{where}: field {field!r} must be a finite number, got {shown_value(value)}")
    try:
        f = float(value)
    except OverflowError:  # an integer beyond every float
        f = math.inf
    if not math.isfinite(f):
        raise InputError(f"{where}: field {field!r} must be a finite number, got {shown_value(value)}")
    return f


def _object(raw: Any, where: str, domain: Domain, size: tuple[float, float] | None) -> SceneObject:
    """Returns the SceneObject of one JSON object; sizes from the object, else from `size`."""
    if not isinstance(raw, dict):
        raise InputError(f"{where}: expected an object, got {type(raw).__name__}")
    category = raw.get("category")
    if not isinstance(category, str):
        raise InputError(f"{where}: missing field 'category'")
    if category not in domain.vocabulary:
        raise InputError(f"{where}: field 'category': {shown_value(category)} is not in the vocabulary of {domain.name}")
    if size is None or "width" in raw or "height" in raw:
        w, h = _number(raw.get("width"), where, "width"), _number(raw.get("height"), where, "height")
    else:
        w, h = size
    if w <= 0 or h <= 0:
        raise InputError(f"{where}: width and height must be positive")
    yaw = _number(raw.get("yaw"), where, "yaw", False)  # absent: 0, the axis-aligned box
    obj = SceneObject(category, w, h, _number(raw.get("x"), where, "x", size is not None),
                      _number(raw.get("y"), where, "y", size is not None), yaw=0.0 if math.isnan(yaw) else yaw)
    _check_drawable(obj, where, domain)
    return obj


def _check_drawable(obj: SceneObject, where: str, domain: Domain) -> None:
    why = undrawable_field(obj, domain)
    if why is not None:
        raise InputError(f"{where}: {why}")


def _nominal_size(domain: Domain, category: str) -> tuple[float, float]:
    spec = domain.vocabulary[category]
    return (sum(spec.width) / 2.0, sum(spec.height) / 2.0)


def _scene_list(doc: Any, path: Path) -> list[dict]:
    if not isinstance(doc, dict) or not isinstance(doc.get("scenes"), list):
        raise InputError(f"{path}: expected {{\"scenes\": [...]}} at the top level")
    for i, raw in enumerate(doc["scenes"]):
        if not isinstance(raw, dict) or not isinstance(raw.get("id"), str):
            raise InputError(f"{path}: scenes[{i}]: missing field 'id'")
    return doc["scenes"]


def _read_json(path: Path) -> Any:
    # NaN and Infinity are not JSON; refuse them instead of letting Python accept them.
    return read_json(path, parse_constant=lambda c: _bad_constant(path, c))


def _bad_constant(path: Path, constant: str) -> None:
    raise InputError(f"{path}: {constant} is not a finite number")


def load_scenes(path: Path, domain: Domain) -> list[Scene]:
    """Returns the scenes of a scene file, in file order (objects without pose allowed)."""
    scenes = []
    for raw in _scene_list(_read_json(path), path):
        where = f"{path}: scene {quote_id(raw['id'])}"
        objects = raw.get("objects")
        if not isinstance(objects, list) or not objects:
            raise InputError(f"{where}: field 'objects' must be a non-empty list")
        scenes.append(Scene(raw["id"], [_object(o, f"{where}: object {k}", domain, None)
                                        for k, o in enumerate(objects)]))
    return scenes


def load_samples(path: Path, domain: Domain, sizes_from: Path | None) -> list[tuple[str, list[Scene]]]:
    """Returns [(scene id, its K sampled layouts)] of a samples file."""
    sized = {s.id: s for s in load_scenes(sizes_from, domain)} if sizes_from else {}
    out = []
    for raw in _scene_list(_read_json(path), path):
        where = f"{path}: scene {quote_id(raw['id'])}"
        samples = raw.get("samples")
        if not isinstance(samples, list) or not samples:
            raise InputError(f"{where}: field 'samples' must be a non-empty list")
        if sizes_from and raw["id"] not in sized:
            raise InputError(f"{where}: not in {sizes_from}")
        layouts = []
        for k, sample in enumerate(samples):
            if not isinstance(sample, list) or not sample:
                raise InputError(f"{where}: sample {k} must be a non-empty list of objects")
            ref = sized.get(raw["id"])
            if ref is not None and len(ref) != len(sample):
                raise InputError(f"{where}: sample {k} has {len(sample)} objects, {sizes_from} has {len(ref)}")
            objs = []
            for j, o in enumerate(sample):
                cat = o.get("category") if isinstance(o, dict) else None
                size = ((ref.objects[j].width, ref.objects[j].height) if ref is not None
                        else _nominal_size(domain, cat) if cat in domain.vocabulary else (1.0, 1.0))
                objs.append(_object(o, f"{where}: sample {k}: object {j}", domain, size))
            layouts.append(Scene(raw["id"], objs))
        out.append((raw["id"], layouts))
    return out


def load_table(path: Path, domain: Domain) -> list[Scene]:
    """Returns the scenes of a parquet layout table of `domain`, in table order."""
    df = read_table(path, LAYOUT_SCHEMA)
    check_finite(df, path)
    other = sorted(set(df["domain"]) - {domain.name})
    if other:
        raise InputError(f"{path}: holds rows of domain {shown_value(other[0])}, not {domain.name!r}")
    scenes = frame_to_scenes(df)
    for scene in scenes:
        for k, obj in enumerate(scene.objects):
            _check_drawable(obj, f"{path}: scene {quote_id(scene.id)}: object {k}", domain)
    return scenes


def _select(ids: list[str], wanted: list[str] | None, limit: int, path: Path, fits: int, notes: list[str]) -> list[int]:
    """Returns the indices to draw: the --scene ids (in that order), then at most --max, and at
    most `fits`, the scenes that one PNG holds; what is left out is said in `notes`."""
    if wanted:
        unknown = [w for w in wanted if w not in ids]
        if unknown:
            raise InputError(f"{path}: no scene {shown_value(unknown[0])}")
        chosen = [ids.index(w) for w in wanted]
    else:
        chosen = list(range(len(ids)))
    if limit < 1:
        raise InputError(f"--max must be at least 1, got {limit}")
    if len(chosen) > limit:
        notes.append(f"drawing the first {limit} of {len(chosen)} scenes of {path} (--max)")
        chosen = chosen[:limit]
    if len(chosen) > fits:
        notes.append(f"drawing the first {fits} of {len(chosen)} scenes of {path} ({_BOUND})")
        chosen = chosen[:fits]
    return chosen


_BOUND = f"a PNG holds at most {MAX_PANELS} panels, {MAX_SIDE_PX:,} px a side"


def _check_output(args: argparse.Namespace, max_cols: int) -> None:
    """Refuses, before any work, an --output that is one of the inputs and an --ncols that no
    PNG holds."""
    for flag, given in (("--input", args.input), ("--scenes", args.sizes_from), ("--params", args.params)):
        if given is not None and same_file(args.output, given):
            raise InputError(f"--output {args.output} is the {flag} file; write the PNG elsewhere")
    if not 1 <= args.ncols <= max_cols:
        raise InputError(f"--ncols must be 1 to {max_cols}, got {args.ncols} ({_BOUND})")


def run(args: argparse.Namespace) -> int:
    domain = load_domain(load_params(args.params), args.domain)
    max_cols, max_rows = grid_limits(domain)
    _check_output(args, max_cols)
    notes: list[str] = []
    path: Path = args.input
    if not path.exists():
        raise InputError(f"{path}: not found")
    fits = min(MAX_PANELS, args.ncols * max_rows)
    if path.suffix == ".parquet":
        scenes = load_table(path, domain)  # read_table refuses what is no regular file
        pick = _select([s.id for s in scenes], args.scene, args.max, path, fits, notes)
        drawn = [scenes[i] for i in pick]
        titles = [f"{quote_id(s.id)} ({s.meta.get('split', '')})" for s in drawn]
        ncols = args.ncols
    else:
        listed = _scene_list(_read_json(path), path)
        if listed and "samples" in listed[0]:
            per_scene = load_samples(path, domain, args.sizes_from)
            # One row per scene: as many samples as a row holds, as many scenes as the rows.
            ncols = min(max(len(layouts) for _, layouts in per_scene), max_cols)
            most = max(len(layouts) for _, layouts in per_scene)
            if most > ncols:
                notes.append(f"drawing the first {ncols} of the {most} samples of each scene of {path} ({_BOUND})")
            pick = _select([sid for sid, _ in per_scene], args.scene, args.max, path,
                           min(max_rows, MAX_PANELS // ncols), notes)
            note = "" if args.sizes_from else ", nominal sizes"
            drawn, titles = [], []
            for i in pick:
                sid, layouts = per_scene[i]
                drawn += layouts[:ncols]
                titles += [f"{quote_id(sid)} sample {k + 1}/{len(layouts)}{note}" for k in range(min(ncols, len(layouts)))]
        else:
            scenes = load_scenes(path, domain)
            pick = _select([s.id for s in scenes], args.scene, args.max, path, fits, notes)
            drawn = [scenes[i] for i in pick]
            titles = [quote_id(s.id) for s in drawn]
            ncols = args.ncols
    if not drawn:
        raise InputError(f"{path}: no scenes to draw")
    # The notes go to stdout, or to stderr where the PNG itself goes to stdout.
    out = sys.stderr if is_stdout(args.output) else sys.stdout
    for line in notes:
        print(line, file=out)
    render_grid(drawn, domain, args.output, titles=titles, ncols=ncols)
    print(f"wrote {args.output}: {len(drawn)} layout(s) of {domain.name}", file=out)
    return 0
