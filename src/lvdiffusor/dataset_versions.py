"""What changed between two versions of the datasets (`lvd data diff A B`).

A version is a dataset folder (data/D/dataset), one variant file, or a git revision whose
variant files are read through `dvc.api.DVCFileSystem` (from the DVC cache or remote, as DVC
resolves them).
For each (domain, variant) present in either version the diff reports the scenes and objects
added and removed, per-category counts, and the shift of each category's position distribution:
the mean x/y shift, the change of the x/y standard deviation, and the 2-D energy distance.

An object is identified by (scene_id, object_index, category): an object whose category changed
counts as one removed and one added; one that only moved counts as moved.
"""

from __future__ import annotations

import json
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np
import pandas as pd
from scipy.spatial.distance import cdist

from lvdiffusor.data import SchemaError
from lvdiffusor.dataset_variants import VARIANTS, read_variant
from lvdiffusor.errors import LvdError, quote_id
from lvdiffusor.geometry import angular_distance

ENERGY_MAX_POINTS = 2000  # beyond this many positions, a fixed-seed subsample keeps it O(n^2) small
MOVED_TOL_M = 1e-6  # float32 positions: below this an object has not moved
TURNED_TOL = np.radians(1.0)  # an object whose yaw changed by more (modulo its symmetry) has turned


class DiffError(LvdError, ValueError):
    """A version to compare cannot be found or read."""


@dataclass
class Version:
    """One side of a diff: its label and its tables by (domain, variant)."""

    label: str
    tables: dict[tuple[str, str], pd.DataFrame]


def _split_by_domain(df: pd.DataFrame, variant: str) -> dict[tuple[str, str], pd.DataFrame]:
    return {(str(d), variant): g.reset_index(drop=True) for d, g in df.groupby("domain", sort=True)}


def _variant_of(df: pd.DataFrame, path: Path) -> str:
    names = sorted(set(df["variant"]))
    if len(names) > 1:
        raise DiffError(f"{path}: holds several variants {names}")
    return names[0] if names else path.stem


def _wanted(key: tuple[str, str], domain: str | None, variant: str | None) -> bool:
    return (domain is None or key[0] == domain) and (variant is None or key[1] == variant)


# The columns the diff groups, sorts and matches by: a null in one would drop rows silently or
# fail deep in pandas. (A null position is a NaN, which read_variant's finiteness check names.)
KEY_COLUMNS = ("scene_id", "domain", "split", "object_index", "category", "variant")
# An object's identity in one file: a repeated one (a duplicated row) would be matched twice.
OBJECT_KEY = ["domain", "scene_id", "object_index"]


def check_keys(df: pd.DataFrame, where: str | Path) -> None:
    """Raises SchemaError naming the file `where` and the column of the first null key, or the
    scene whose object index is repeated (a duplicated row)."""
    for column in KEY_COLUMNS:
        null = df[column].isna().to_numpy()
        if null.any():
            row = int(np.flatnonzero(null)[0])
            sid = df["scene_id"].iloc[row]
            scene = f"row {row}" if pd.isna(sid) else f"scene {quote_id(str(sid))}"
            n = int(null.sum())
            raise SchemaError(f"{where}: {scene}: column {column!r} is null ({n} row{'s' * (n != 1)}); "
                              "a dataset file holds no nulls")
    counts = df.groupby(OBJECT_KEY, sort=False).size()
    repeated = counts[counts > 1]
    if len(repeated):
        (_, sid, index), times = repeated.index[0], int(repeated.iloc[0])
        raise SchemaError(f"{where}: scene {quote_id(str(sid))}: column 'object_index': {index} appears {times} times "
                          "(duplicated rows?); each object of a scene has its own index")


def load_path(path: Path, domain: str | None = None, variant: str | None = None) -> Version:
    """Returns the tables of a dataset folder ({variant}.parquet) or of one variant file."""
    files = [path] if path.is_file() else [path / f"{v}.parquet" for v in VARIANTS if (path / f"{v}.parquet").exists()]
    if not files:
        raise DiffError(f"{path}: no dataset variant files ({', '.join(f'{v}.parquet' for v in VARIANTS)})")
    tables: dict[tuple[str, str], pd.DataFrame] = {}
    for f in files:
        df = read_variant(f)
        check_keys(df, f)
        tables.update(_split_by_domain(df, _variant_of(df, f)))
    return Version(str(path), {k: t for k, t in tables.items() if _wanted(k, domain, variant)})


def _is_revision(spec: str, repo: Path) -> bool:
    out = subprocess.run(["git", "rev-parse", "--verify", "--quiet", f"{spec}^{{commit}}"],
                         cwd=repo, capture_output=True, text=True, timeout=30)
    return out.returncode == 0


def load_revision(rev: str, repo: Path, domain: str | None = None, variant: str | None = None) -> Version:
    """Returns the variant files of git revision `rev` of `repo`, read through dvc.api.

    One DVCFileSystem per revision (dvc.api's filesystem, what dvc.api.open uses inside) serves
    every file, instead of building the revision's repository again for each of them.
    """
    from dvc.api import DVCFileSystem
    from dvc.exceptions import DvcException

    tables: dict[tuple[str, str], pd.DataFrame] = {}
    variants = [variant] if variant else list(VARIANTS)
    try:
        fs = DVCFileSystem(str(repo), rev=rev)
    except DvcException as err:
        raise DiffError(f"revision {rev}: cannot be read with DVC: {err}") from None
    # The revision's own domains: the folders its pipeline wrote under data/.
    domains = [domain] if domain else sorted(Path(p).name for p in fs.ls("data", detail=False)) if fs.exists("data") else []
    with tempfile.TemporaryDirectory(prefix="lvd-diff-") as scratch:
        for d in domains:
            for v in variants:
                rel = f"data/{d}/dataset/{v}.parquet"
                if not fs.exists(rel):
                    continue  # this revision has no such variant file; the diff says so
                try:
                    with fs.open(rel, mode="rb") as fh:
                        data = fh.read()
                except (OSError, DvcException) as err:
                    raise DiffError(f"{rev}:{rel}: cannot be read (is it in the DVC cache? `dvc fetch`): {err}") from None
                local = Path(scratch) / d / f"{v}.parquet"
                local.parent.mkdir(parents=True, exist_ok=True)
                local.write_bytes(data)
                try:
                    df = read_variant(local)
                    check_keys(df, local)
                except SchemaError as err:
                    # Name the file as the user knows it (rev:path), not the scratch copy.
                    raise SchemaError(str(err).replace(str(local), f"{rev}:{rel}")) from None
                tables[(d, v)] = df
    if not tables:
        which = f"data/{domain or '*'}/dataset/{variant or '*'}.parquet"
        raise DiffError(f"revision {rev}: no dataset files {which} "
                        "(committed as DVC outputs? in the DVC cache? `dvc fetch` brings them)")
    return Version(rev, tables)


def load_version(spec: str, repo: Path, domain: str | None = None, variant: str | None = None) -> Version:
    """Returns the version named by `spec`: an existing path, else a git revision of `repo`."""
    path = Path(spec)
    if path.exists():
        return load_path(path, domain, variant)
    if _is_revision(spec, repo):
        return load_revision(spec, repo, domain, variant)
    raise DiffError(f"{spec}: neither a dataset path nor a git revision of {repo}")


def energy_distance_2d(a: np.ndarray, b: np.ndarray, seed: int = 0) -> float:
    """Returns the energy distance (m) between two sets of 2-D points, as scipy defines it in 1-D:
    sqrt(2 E|X-Y| - E|X-X'| - E|Y-Y'|)."""
    rng = np.random.default_rng(seed)
    if len(a) > ENERGY_MAX_POINTS:
        a = a[rng.choice(len(a), ENERGY_MAX_POINTS, replace=False)]
    if len(b) > ENERGY_MAX_POINTS:
        b = b[rng.choice(len(b), ENERGY_MAX_POINTS, replace=False)]
    value = 2 * cdist(a, b).mean() - cdist(a, a).mean() - cdist(b, b).mean()
    return float(np.sqrt(max(value, 0.0)))


def _objects(df: pd.DataFrame) -> pd.DataFrame:
    return df.set_index(["scene_id", "object_index", "category"])[["x", "y", "width", "height", "yaw"]]


def _circular_shift_deg(ya: np.ndarray, yb: np.ndarray, symmetry: str) -> float | None:
    """Returns the turn (degrees) from the circular mean yaw of `ya` to that of `yb`, modulo the
    symmetry (means of exp(i k yaw), k = 2 for pi, 1 for none); None for a round category, or
    where a mean is undefined (yaws spread evenly round the circle)."""
    k = {"none": 1.0, "pi": 2.0}.get(symmetry)
    if k is None:
        return None
    ma, mb = np.exp(1j * k * ya).mean(), np.exp(1j * k * yb).mean()
    if abs(ma) < 1e-9 or abs(mb) < 1e-9:
        return None
    return float(np.degrees(np.angle(mb / ma) / k))


def _category_rows(a: pd.DataFrame, b: pd.DataFrame, symmetry: Mapping[str, str]) -> list[dict]:
    rows = []
    for c in sorted(set(a["category"]) | set(b["category"])):
        pa_ = a.loc[a["category"] == c, ["x", "y"]].to_numpy(np.float64)
        pb_ = b.loc[b["category"] == c, ["x", "y"]].to_numpy(np.float64)
        row = {"category": c, "a": len(pa_), "b": len(pb_), "delta": len(pb_) - len(pa_)}
        if len(pa_) and len(pb_):
            ma, mb = pa_.mean(axis=0), pb_.mean(axis=0)
            sa, sb = pa_.std(axis=0), pb_.std(axis=0)
            row.update(mean_shift_x=float(mb[0] - ma[0]), mean_shift_y=float(mb[1] - ma[1]),
                       std_change_x=float(sb[0] - sa[0]), std_change_y=float(sb[1] - sa[1]),
                       energy_distance=energy_distance_2d(pa_, pb_),
                       yaw_shift_deg=_circular_shift_deg(a.loc[a["category"] == c, "yaw"].to_numpy(np.float64),
                                                         b.loc[b["category"] == c, "yaw"].to_numpy(np.float64),
                                                         symmetry.get(c, "none")))
        rows.append(row)
    return rows


def diff_tables(a: pd.DataFrame | None, b: pd.DataFrame | None, symmetry: Mapping[str, str] | None = None) -> dict:
    """Returns what changed from table `a` to table `b` (either may be missing: None); a
    category's yaw shift honours its symmetry in `symmetry` (none where it is not named)."""
    empty = pd.DataFrame({c: pd.Series(dtype=t) for c, t in
                          (("scene_id", str), ("split", str), ("object_index", "int16"), ("category", str),
                           ("x", "float32"), ("y", "float32"), ("width", "float32"), ("height", "float32"),
                           ("yaw", "float32"))})
    a = empty if a is None else a
    b = empty if b is None else b
    sa, sb = set(a["scene_id"]), set(b["scene_id"])
    oa, ob = _objects(a), _objects(b)
    common = oa.index.intersection(ob.index)
    moved = (np.hypot(ob.loc[common, "x"].to_numpy(np.float64) - oa.loc[common, "x"].to_numpy(np.float64),
                      ob.loc[common, "y"].to_numpy(np.float64) - oa.loc[common, "y"].to_numpy(np.float64))
             > MOVED_TOL_M)
    symmetry = symmetry or {}
    kinds = np.array([symmetry.get(c, "none") for c in common.get_level_values("category")], dtype=object)
    ya, yb = oa.loc[common, "yaw"].to_numpy(np.float64), ob.loc[common, "yaw"].to_numpy(np.float64)
    turned = sum(int((angular_distance(yb[kinds == k], ya[kinds == k], k) > TURNED_TOL).sum()) for k in set(kinds))
    splits = sorted(set(a["split"]) | set(b["split"]))
    per_split = {s: {"a": int(a.loc[a["split"] == s, "scene_id"].nunique()),
                     "b": int(b.loc[b["split"] == s, "scene_id"].nunique())} for s in splits}
    return {
        "scenes": {"a": len(sa), "b": len(sb), "added": len(sb - sa), "removed": len(sa - sb),
                   "added_ids": sorted(sb - sa), "removed_ids": sorted(sa - sb), "per_split": per_split},
        "objects": {"a": len(oa), "b": len(ob), "added": int(len(ob.index.difference(oa.index))),
                    "removed": int(len(oa.index.difference(ob.index))), "moved": int(moved.sum()),
                    "turned": turned},
        "categories": _category_rows(a, b, symmetry),
    }


def diff_versions(a: Version, b: Version, symmetry: Mapping[str, str] | None = None) -> dict:
    """Returns {"a", "b", "tables": [{domain, variant, in_a, in_b, ...diff}]} for two versions."""
    keys = sorted(set(a.tables) | set(b.tables))
    if not keys:
        raise DiffError(f"nothing to compare between {a.label} and {b.label} (check --domain/--variant)")
    out = []
    for key in keys:
        ta, tb = a.tables.get(key), b.tables.get(key)
        out.append({"domain": key[0], "variant": key[1], "in_a": ta is not None, "in_b": tb is not None,
                    **diff_tables(ta, tb, symmetry)})
    return {"a": a.label, "b": b.label, "tables": out}


def _fmt(v: float | None, spec: str = "+.3f") -> str:
    return "" if v is None else format(v, spec)


def format_diff(diff: dict, max_ids: int = 8) -> str:
    """Returns the diff as readable text: a block per (domain, variant) and a category table."""
    lines = [f"dataset diff  A = {diff['a']}  B = {diff['b']}"]
    for t in diff["tables"]:
        where = "" if t["in_a"] and t["in_b"] else ("  (only in B)" if t["in_b"] else "  (only in A)")
        sc, ob = t["scenes"], t["objects"]
        lines += ["", f"== {t['domain']} / {t['variant']}{where}",
                  f"scenes   A {sc['a']:>5}  B {sc['b']:>5}  added {sc['added']}  removed {sc['removed']}",
                  f"objects  A {ob['a']:>5}  B {ob['b']:>5}  added {ob['added']}  removed {ob['removed']}  moved {ob['moved']}"
                  f"  turned {ob['turned']}",
                  "splits   " + "  ".join(f"{s} {v['a']}->{v['b']}" for s, v in sc["per_split"].items())]
        for name in ("added_ids", "removed_ids"):
            ids = sc[name]
            if ids:
                more = f" ... (+{len(ids) - max_ids})" if len(ids) > max_ids else ""
                lines.append(f"{name.replace('_ids', ''):<9}{' '.join(ids[:max_ids])}{more}")
        header = (f"{'category':<10}{'A':>6}{'B':>6}{'delta':>7}{'dx mean':>9}"
                  f"{'dy mean':>9}{'dx std':>8}{'dy std':>8}{'energy':>8}{'yaw':>7}")
        lines.append(header)
        for r in t["categories"]:
            lines.append(f"{r['category']:<10}{r['a']:>6}{r['b']:>6}{r['delta']:>+7}"
                         f"{_fmt(r.get('mean_shift_x')):>9}{_fmt(r.get('mean_shift_y')):>9}"
                         f"{_fmt(r.get('std_change_x')):>8}{_fmt(r.get('std_change_y')):>8}"
                         f"{_fmt(r.get('energy_distance'), '.3f'):>8}{_fmt(r.get('yaw_shift_deg'), '+.1f'):>7}")
    lines.append("")
    lines.append("positions in metres; dx/dy mean: shift of the category's mean (B - A); "
                 "std: change of its spread; energy: 2-D energy distance; yaw: turn of the category's "
                 "circular mean yaw in degrees, modulo its symmetry (blank for a round one); turned: "
                 "objects of both versions whose yaw changed by more than 1 degree")
    return "\n".join(lines)


def to_json(diff: dict) -> str:
    return json.dumps(diff, indent=2, allow_nan=False)


__all__ = ["Version", "DiffError", "load_version", "load_path", "load_revision", "diff_versions", "diff_tables",
           "format_diff", "to_json", "energy_distance_2d"]
