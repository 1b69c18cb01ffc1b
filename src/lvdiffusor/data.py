"""The parquet data contract (DESIGN.md section 4): long format, one row per object.

Every table is written with an explicit pyarrow schema, atomically, and read back with a check
that names the file and the column when the schema does not match. Nothing is coerced.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from lvdiffusor.errors import LvdError
from lvdiffusor.io import atomic_path, file_kind
from lvdiffusor.scene import Scene, SceneObject

# The columns every layout table has, in this order.
LAYOUT_SCHEMA: dict[str, pa.DataType] = {
    "scene_id": pa.string(),
    "domain": pa.string(),
    "split": pa.string(),
    "object_index": pa.int16(),
    "category": pa.string(),
    "width": pa.float32(),
    "height": pa.float32(),
    "x": pa.float32(),
    "y": pa.float32(),
    "yaw": pa.float32(),  # radians, counter-clockwise from +x (DESIGN.md section 5)
}
# The one column a table written before it may lack: such a table reads with yaw 0, the
# axis-aligned boxes it described (so older dataset versions still diff and load).
DEFAULT_ZERO = ("yaw",)

# One row per prompt: the scene it seeds and the objects it asks for.
PROMPTS_SCHEMA: dict[str, pa.DataType] = {
    "scene_id": pa.string(),
    "domain": pa.string(),
    "split": pa.string(),
    "seed": pa.int64(),
    "prompt": pa.string(),
    "requested": pa.string(),  # JSON object {category: count}, in prompt order
}

SPLITS = ("train", "val", "test")

# The tables between stages (docs/ARCHITECTURE.md): the layout columns plus provenance.
DETECTIONS_SCHEMA: dict[str, pa.DataType] = {
    **LAYOUT_SCHEMA,
    "confidence": pa.float32(), "prompt": pa.string(), "seed": pa.int64(),
    "image_path": pa.string(), "vlm": pa.string(), "detector": pa.string(),
}
REFINED_SCHEMA: dict[str, pa.DataType] = {
    **LAYOUT_SCHEMA,
    "prompt": pa.string(), "seed": pa.int64(), "image_path": pa.string(), "vlm": pa.string(),
    "detector": pa.string(), "llm": pa.string(),
    "removed": pa.string(),  # JSON list of {id, category, reason}
    "moved": pa.string(),  # JSON {new_index: {from, dx, dy}}
}
TEXT_ONLY_SCHEMA: dict[str, pa.DataType] = {**LAYOUT_SCHEMA, "prompt": pa.string(), "seed": pa.int64(), "llm": pa.string()}
# The goals every method gave in one seed's evaluation (data/D/eval/goals_S.parquet): one row per
# object of each of the K samples, objects in the test scene's order.
GOALS_SCHEMA: dict[str, pa.DataType] = {
    "test_set": pa.string(), "method": pa.string(), "scene_id": pa.string(), "sample": pa.int16(),
    "object_index": pa.int16(), "x": pa.float32(), "y": pa.float32(), "yaw": pa.float32(),
}
REJECTIONS_SCHEMA: dict[str, pa.DataType] = {
    "scene_id": pa.string(), "domain": pa.string(), "stage": pa.string(), "reason": pa.string(),
}


class SchemaError(LvdError, ValueError):
    """A table does not match the schema it must have."""


def layout_schema(extra: Mapping[str, pa.DataType] | None = None) -> dict[str, pa.DataType]:
    """Returns LAYOUT_SCHEMA followed by the table's provenance columns."""
    schema = dict(LAYOUT_SCHEMA)
    for name, typ in (extra or {}).items():
        if name in schema:
            raise ValueError(f"column {name!r} is already part of the layout schema")
        schema[name] = typ
    return schema


def write_table(df: pd.DataFrame, path: str | Path, schema: Mapping[str, pa.DataType]) -> None:
    """Writes `df` to parquet at `path` with exactly `schema`, atomically."""
    missing = [c for c in schema if c not in df.columns]
    if missing:
        raise SchemaError(f"{path}: missing column {missing[0]!r}")
    arrays = []
    for name, typ in schema.items():
        try:
            arrays.append(pa.array(df[name].tolist(), type=typ))
        except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError, ValueError) as err:
            raise SchemaError(f"{path}: column {name!r} cannot be written as {typ}: {err}") from None
    table = pa.Table.from_arrays(arrays, schema=pa.schema(list(schema.items())))
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def read_table(path: str | Path, schema: Mapping[str, pa.DataType]) -> pd.DataFrame:
    """Returns the parquet table at `path` after checking it holds `schema` exactly.

    Extra columns are kept; a missing column or one of another type raises SchemaError naming
    the file and the column. A file whose footer reads but whose data does not (corrupt pages:
    "Corrupt snappy compressed data.") raises SchemaError "<path>: unreadable parquet: <reason>".
    """
    path = Path(path)
    if not path.exists():
        raise SchemaError(f"{path}: not found")
    if not path.is_file():  # a FIFO would block the read forever; parquet needs a seekable file
        raise SchemaError(f"{path}: not a regular file ({file_kind(path.stat().st_mode)}); a parquet table is a file")
    try:
        actual = pq.read_schema(path)
    except MemoryError:
        raise
    except (pa.ArrowException, OSError) as err:
        raise SchemaError(f"{path}: not a readable parquet file: {err}") from None
    absent = []
    for name, typ in schema.items():
        idx = actual.get_field_index(name)
        if idx < 0 and name in DEFAULT_ZERO:
            absent.append(name)
            continue
        if idx < 0:
            raise SchemaError(f"{path}: missing column {name!r}")
        if not _same_type(actual.field(idx).type, typ):
            raise SchemaError(
                f"{path}: column {name!r} has type {actual.field(idx).type}, expected {typ}"
            )
    try:
        df = pq.read_table(path).to_pandas()
    except MemoryError:  # pyarrow's ArrowMemoryError too: no fault of the file
        raise
    except (pa.ArrowException, OSError) as err:  # ArrowInvalid, ArrowIOError (an OSError), ...
        reason = " ".join(str(err).split()) or type(err).__name__  # pyarrow's reasons run over lines
        raise SchemaError(f"{path}: unreadable parquet: {reason}") from None
    for name in absent:
        df[name] = np.zeros(len(df), dtype=np.float32)
    return df


def _same_type(actual: pa.DataType, expected: pa.DataType) -> bool:
    # string and large_string are one logical type (pandas 3 writes the latter by default).
    if pa.types.is_string(expected) or pa.types.is_large_string(expected):
        return pa.types.is_string(actual) or pa.types.is_large_string(actual)
    return actual.equals(expected)


def scenes_to_frame(
    scenes: Iterable[Scene],
    domain: str,
    split: str | Mapping[str, str],
    columns: Sequence[str] = (),
) -> pd.DataFrame:
    """Returns the long-format frame of `scenes`.

    `split` is one split for all, or {scene_id: split}. Each name in `columns` is taken from
    the scene's `meta` and repeated on every row of that scene.
    """
    rows = []
    for scene in scenes:
        s = split if isinstance(split, str) else split[scene.id]
        for i, o in enumerate(scene.objects):
            row = {
                "scene_id": scene.id,
                "domain": domain,
                "split": s,
                "object_index": i,
                "category": o.category,
                "width": o.width,
                "height": o.height,
                "x": o.x,
                "y": o.y,
                "yaw": o.yaw,
            }
            for c in columns:
                if c == "confidence":
                    row[c] = o.confidence
                else:
                    row[c] = scene.meta.get(c)
            rows.append(row)
    cols = list(LAYOUT_SCHEMA) + list(columns)
    return pd.DataFrame(rows, columns=cols)


def frame_to_scenes(df: pd.DataFrame, meta_columns: Sequence[str] = ()) -> list[Scene]:
    """Returns the scenes of a long-format frame, in first-appearance order of scene_id."""
    if df.empty:
        return []
    # One stable sort and plain numpy columns: itertuples per scene dominated big tables.
    codes, uniques = pd.factorize(df["scene_id"], sort=False)
    order = np.lexsort((df["object_index"].to_numpy(), codes))
    codes = codes[order]
    cat = df["category"].to_numpy()[order]
    cols = {c: df[c].to_numpy(dtype=np.float64)[order] for c in ("width", "height", "x", "y")}
    conf = df["confidence"].to_numpy(dtype=np.float64)[order] if "confidence" in df.columns else None
    yaw = df["yaw"].to_numpy(dtype=np.float64)[order] if "yaw" in df.columns else None
    split = df["split"].to_numpy()[order]
    dom = df["domain"].to_numpy()[order]
    meta_arrays = {c: df[c].to_numpy()[order] for c in meta_columns}
    bounds = np.flatnonzero(np.diff(codes)) + 1
    starts = np.concatenate([[0], bounds])
    ends = np.concatenate([bounds, [len(codes)]])
    scenes = []
    for a, b in zip(starts, ends):
        objs = [
            SceneObject(
                category=str(cat[i]),
                width=float(cols["width"][i]),
                height=float(cols["height"][i]),
                x=float(cols["x"][i]),
                y=float(cols["y"][i]),
                confidence=float(conf[i]) if conf is not None else 1.0,
                yaw=float(yaw[i]) if yaw is not None else 0.0,
            )
            for i in range(a, b)
        ]
        meta = {"split": split[a], "domain": dom[a]}
        for c, arr in meta_arrays.items():
            meta[c] = arr[a]
        scenes.append(Scene(str(uniques[codes[a]]), objs, meta))
    return scenes


def check_finite(df: pd.DataFrame, path: str | Path, columns: Sequence[str] = ("width", "height", "x", "y", "yaw")) -> None:
    """Raises SchemaError naming the scene and column of the first NaN or infinite value."""
    for c in columns:
        bad = ~np.isfinite(df[c].to_numpy(dtype=np.float64))
        if bad.any():
            row = df[bad].iloc[0]
            raise SchemaError(f"{path}: scene {row['scene_id']}: column {c!r} is not finite")
