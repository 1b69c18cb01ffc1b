"""Sharding the image stages by scene index (DESIGN.md section 7), and merging the shards.

`imagine` and `detect` cost seconds of GPU per image with real models. A shard `i/n` takes the
scenes whose row index in prompts.parquet is i modulo n and writes its part under
data/<domain>/shards/<stage>/<i>-of-<n>/. A launcher (Hydra's joblib locally, submitit on
SLURM) runs the shards; `--merge n` then joins the parts into the stage's usual outputs, in
prompt order, so the merge gives the same bytes as one unsharded run.
"""

from __future__ import annotations

import re
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import pandas as pd
import pyarrow as pa

from lvdiffusor.data import read_table, write_table
from lvdiffusor.errors import LvdError
from lvdiffusor.io import write_json

DONE = "shard.json"  # written last: a shard folder without it is incomplete


class ShardError(LvdError):
    """A shard specification is malformed, or a shard to merge is missing or incomplete."""


@dataclass(frozen=True)
class Shard:
    index: int
    count: int

    @classmethod
    def parse(cls, text: str | None) -> "Shard | None":
        """Returns the shard of 'i/n' (None for None or empty)."""
        if text is None or str(text).strip() in ("", "None", "null"):
            return None
        m = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", str(text))
        if not m or not int(m.group(1)) < int(m.group(2)):
            raise ShardError(f"shard {text!r}: expected i/n with 0 <= i < n, e.g. shard=0/4")
        return cls(int(m.group(1)), int(m.group(2)))

    def select(self, items):
        """Returns the rows of a DataFrame (or items of a list) whose position is `index` modulo `count`."""
        if isinstance(items, pd.DataFrame):
            return items.iloc[self.index :: self.count]
        return list(items)[self.index :: self.count]

    def folder(self, data_dir: Path, stage: str) -> Path:
        return data_dir / "shards" / stage / f"{self.index}-of-{self.count}"


def finish(folder: Path, metrics: Mapping) -> None:
    """Marks a shard folder complete (its metrics are merged later)."""
    write_json(folder / DONE, dict(metrics))


def shard_folders(data_dir: Path, stage: str, count: int) -> list[Path]:
    """Returns the `count` complete shard folders of `stage`, or raises naming the first missing."""
    folders = [Shard(i, count).folder(data_dir, stage) for i in range(count)]
    for f in folders:
        if not (f / DONE).exists():
            raise ShardError(f"{f}: shard missing or incomplete; run it with shard={f.name.replace('-of-', '/')}")
    return folders


def merge_tables(parts: Sequence[Path], schema: Mapping[str, pa.DataType], order: Sequence[str], out: Path) -> pd.DataFrame:
    """Writes the union of the parquet `parts` to `out`, scenes in `order`; returns it."""
    frames = [read_table(p, schema) for p in parts]
    merged = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=list(schema))
    rank = {sid: k for k, sid in enumerate(order)}
    unknown = sorted(set(merged["scene_id"]) - set(rank))
    if unknown:
        raise ShardError(f"{out}: shard rows of unknown scene {unknown[0]!r}")
    merged = merged.assign(_rank=merged["scene_id"].map(rank))
    merged = merged.sort_values(["_rank", "object_index"], kind="stable").drop(columns="_rank")
    write_table(merged.reset_index(drop=True), out, schema)
    return merged


def merge_files(parts: Sequence[Path], dest: Path, pattern: str = "*") -> int:
    """Copies the files matching `pattern` of every part folder into `dest`; returns how many."""
    n = 0
    for part in parts:
        for f in sorted(part.glob(pattern)):
            if (dest / f.name).exists():
                raise ShardError(f"{f}: {f.name} is in two shards")
            shutil.copy2(f, dest / f.name)
            n += 1
    return n


def merge_metrics(metrics: Sequence[Mapping]) -> dict:
    """Returns the shard metrics added up (counts and seconds add, lists join in shard order;
    rates are recomputed by the caller)."""
    total: dict = {}
    for m in metrics:
        for k, v in m.items():
            if isinstance(v, list):
                total[k] = total.get(k, []) + v
            elif isinstance(v, bool) or not isinstance(v, (int, float, dict)):
                total.setdefault(k, v)
            elif isinstance(v, dict):
                total[k] = merge_metrics([total.get(k, {}), v])
            else:
                total[k] = total.get(k, 0) + v
    return total
