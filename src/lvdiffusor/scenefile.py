"""Reading a scene file in DESIGN.md section 5's input format (`lvd sample`, `lvd execute`).

`{"scenes": [{"id": "s1", "objects": [{"category", "width", "height", "x"?, "y"?, "yaw"?}, ...]}]}`;
x and y (the initial pose) are optional and come back as NaN when absent; yaw (radians,
counter-clockwise from +x, within one turn) is optional and 0 when absent, so files from before orientation read
as they did.

An input file is read up to MAX_INPUT_BYTES (64 MB, far beyond any scene file a user writes):
a larger file, or a device or FIFO that keeps giving bytes (/dev/zero), is refused after that
many bytes with one line naming it, instead of being read until the memory runs out. A scene id
is shown in messages through errors.quote_id (cut, control characters escaped).
"""

from __future__ import annotations

import json
import math
import os
import stat
from pathlib import Path

import numpy as np

from lvdiffusor.errors import LvdError, quote_id
from lvdiffusor.scene import Scene, SceneObject

FLOAT32_MAX = float(np.finfo(np.float32).max)
MAX_INPUT_BYTES = 64 * 2**20
MAX_INPUT_TEXT = f"{MAX_INPUT_BYTES // 2**20} MB"  # as --help and the messages say it


class InputError(LvdError, ValueError):
    """The scene file is unreadable or malformed."""


def shown_value(v: object) -> str:
    """Returns a short repr of a bad value (a 400-digit integer is not worth printing whole)."""
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 10**20:
        return f"an integer of {len(str(abs(v)))} digits"
    if isinstance(v, str):
        return quote_id(v) if quote_id(v) != v else repr(v)
    text = repr(v) if not isinstance(v, (list, dict)) or len(v) < 100 else f"a {type(v).__name__} of {len(v):,} items"
    return text if len(text) <= 60 else text[:57] + "..."


def read_input_bytes(path: Path) -> bytes:
    """Returns the bytes of an input file; InputError when it is missing, unreadable or larger
    than MAX_INPUT_BYTES (a regular file by its size, anything else after MAX_INPUT_BYTES + 1)."""
    try:
        with open(path, "rb") as f:
            st = os.fstat(f.fileno())
            if stat.S_ISREG(st.st_mode) and st.st_size > MAX_INPUT_BYTES:
                data = b""
                too_big = True
            else:
                data = f.read(MAX_INPUT_BYTES + 1)
                too_big = len(data) > MAX_INPUT_BYTES
    except FileNotFoundError:
        raise InputError(f"{path}: not found") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, not a file") from None
    except OSError as err:
        raise InputError(f"{path}: cannot be read: {err.strerror or err}") from None
    if too_big:
        raise InputError(f"{path}: larger than the {MAX_INPUT_TEXT} an input file may hold")
    return data


def read_json(path: Path, parse_constant=None) -> object:
    """Returns the JSON document of an input file (read_input_bytes' bound, UTF-8); InputError
    in one line for text in another encoding, broken JSON, nesting too deep for the parser and
    integers of more digits than Python converts."""
    data = read_input_bytes(path)
    encoding = json.detect_encoding(data)
    if encoding.startswith(("utf-16", "utf-32")):
        raise InputError(f"{path}: is {encoding.upper()} text; a JSON input file must be UTF-8")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise InputError(f"{path}: not UTF-8 text (byte {err.start}: {err.reason}); "
                         "a JSON input file must be UTF-8") from None
    try:
        return json.loads(text, parse_constant=parse_constant)
    except json.JSONDecodeError as err:
        raise InputError(f"{path}: not valid JSON: {err}") from None
    except RecursionError:
        raise InputError(f"{path}: not valid JSON: nested too deeply") from None
    except LvdError:  # parse_constant's own refusal
        raise
    except ValueError as err:  # an integer of more digits than Python converts (its hint is for programmers)
        raise InputError(f"{path}: not valid JSON: {str(err).split(';')[0]}") from None


def _number(raw: dict, where: str, field: str, required: bool) -> float:
    if field not in raw or raw[field] is None:
        if required:
            raise InputError(f"{where}: missing field {field!r}")
        return math.nan
    v = raw[field]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"{where}: field {field!r} must be a finite number, got {shown_value(v)}")
    try:
        f = float(v)
    except OverflowError:  # an integer beyond every float
        f = math.inf
    # The model computes in float32: a value beyond its range would silently become infinite.
    if not abs(f) <= FLOAT32_MAX:
        raise InputError(f"{where}: field {field!r} must be a finite number within float32's range "
                         f"(|v| <= {FLOAT32_MAX:.4g}), got {shown_value(v)}")
    return f


def read_scenes(path: Path) -> list[Scene]:
    """Returns the scenes of a scene file; InputError names the file, scene and field at fault."""
    doc = read_json(path)
    if not isinstance(doc, dict) or not isinstance(doc.get("scenes"), list):
        raise InputError(f"{path}: expected an object with a list field 'scenes'")
    if not doc["scenes"]:
        raise InputError(f"{path}: field 'scenes' is empty")
    scenes, seen = [], set()
    for k, raw in enumerate(doc["scenes"]):
        if not isinstance(raw, dict):
            raise InputError(f"{path}: scene {k}: expected an object")
        sid = raw.get("id")
        if not isinstance(sid, str) or not sid:
            raise InputError(f"{path}: scene {k}: missing field 'id' (a non-empty string)")
        if sid in seen:
            raise InputError(f"{path}: scene {quote_id(sid)}: field 'id' repeats an earlier scene")
        seen.add(sid)
        objs = raw.get("objects")
        if not isinstance(objs, list):
            raise InputError(f"{path}: scene {quote_id(sid)}: missing field 'objects' (a list)")
        if not objs:
            raise InputError(f"{path}: scene {quote_id(sid)}: field 'objects' is empty")
        objects = []
        for i, o in enumerate(objs):
            where = f"{path}: scene {quote_id(sid)}: object {i}"
            if not isinstance(o, dict):
                raise InputError(f"{where}: expected an object")
            cat = o.get("category")
            if not isinstance(cat, str) or not cat:
                raise InputError(f"{where}: missing field 'category' (a string)")
            w, h = (_number(o, where, f, True) for f in ("width", "height"))
            for f, v in (("width", w), ("height", h)):
                if v <= 0:
                    raise InputError(f"{where}: field {f!r} must be positive, got {v}")
            x, y, yaw = (_number(o, where, f, False) for f in ("x", "y", "yaw"))
            if abs(yaw) > 2.0 * math.pi + 1e-9:  # NaN (absent) passes: yaw 0
                raise InputError(f"{where}: field 'yaw' is in radians, within one turn (|yaw| <= 6.2832), "
                                 f"got {shown_value(o['yaw'])}" + (" (degrees?)" if abs(yaw) <= 360 else ""))
            objects.append(SceneObject(cat, w, h, x, y, yaw=0.0 if math.isnan(yaw) else yaw))
        scenes.append(Scene(sid, objects))
    return scenes
