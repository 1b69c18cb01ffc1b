"""The three dataset variants of a domain (paper, "Collaboratively Collecting Data"), their
splits and their statistics.

- `full`: VLM then LLM, the refined layouts (refined.parquet);
- `no_llm`: the raw detections (detections.parquet), filtered only for being usable;
- `no_vlm`: LLM alone, from the object list (text_only.parquet).

The split of a scene is decided once, by the prompts stage. Each variant keeps the first
`sizes.train` / `sizes.val` usable scenes of its own source in scene-id order, and every variant
holds the same test scenes: the full pipeline's, so all models are evaluated on the same
configurations and none is trained on them.

A scene is usable when it can be a goal layout at all, and nothing more is asked of it (no rule
is checked, nothing is moved or clipped): every category is in the vocabulary, every size is
positive, it has at least MIN_OBJECTS and at most `domain.max_objects` objects, and every box lies
wholly inside the workspace. Unusable scenes are dropped and counted per reason.
"""

from __future__ import annotations

import itertools
import math
import re
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np
import pandas as pd
import pyarrow as pa
from pydantic import BaseModel, ConfigDict, ValidationError
from scipy.optimize import linear_sum_assignment
from tqdm import tqdm

from lvdiffusor.data import (
    DETECTIONS_SCHEMA,
    PROMPTS_SCHEMA,
    REFINED_SCHEMA,
    SPLITS,
    TEXT_ONLY_SCHEMA,
    check_finite,
    frame_to_scenes,
    layout_schema,
    read_table,
    scenes_to_frame,
    write_table,
)
from lvdiffusor.domains import Domain
from lvdiffusor.errors import LvdError
from lvdiffusor.functional import check_orientation, check_rules, has_collision, orientation_cases, out_of_workspace
from lvdiffusor.names import FULL, NO_LLM, NO_VLM, VARIANTS
from lvdiffusor.scene import Scene

# Where each variant's train and val layouts come from (the `source` column): what a variant is.
SOURCE_OF = {FULL: "refined", NO_LLM: "detections", NO_VLM: "text_only"}
MIN_OBJECTS = 2  # one object has no relation to anything: nothing for the model to learn


# What this stage reads of each upstream table (docs/ARCHITECTURE.md); extra columns are kept.
SOURCE_SCHEMAS: dict[str, dict[str, pa.DataType]] = {
    "detections": DETECTIONS_SCHEMA,
    "refined": REFINED_SCHEMA,
    "text_only": TEXT_ONLY_SCHEMA,
}
_BACKENDS = {"detections": ("vlm", "detector"), "refined": ("vlm", "detector", "llm"), "text_only": ("llm",)}

# DESIGN.md section 4 plus provenance. A column that does not apply to a source (no image for the
# text-only layouts, nothing removed from raw detections) holds the empty string, never a null.
PROVENANCE = ("variant", "source", "prompt", "seed", "image_path", "backends", "removed", "moved")
DATASET_SCHEMA = layout_schema({"variant": pa.string(), "source": pa.string(), "prompt": pa.string(),
                                "seed": pa.int64(), "image_path": pa.string(), "backends": pa.string(),
                                "removed": pa.string(), "moved": pa.string()})

DROP_REASONS = ("unknown_category", "nonpositive_size", "too_few_objects", "too_many_objects", "outside_workspace")


class DatasetError(LvdError, ValueError):
    """The upstream tables disagree with each other or would leak test scenes into training."""


def check_variants(names) -> None:
    """Raises DatasetError unless params `variants` (what dvc.yaml iterates) are the variants the
    code builds, in its order."""
    if list(names) != list(VARIANTS):
        raise DatasetError(f"params.yaml variants: must be {list(VARIANTS)} (lvdiffusor.dataset_variants.SOURCE_OF), "
                           f"got {list(names)}")


def scene_order(scene_id: str) -> tuple:
    """Returns the sort key of a scene id: numbers inside it compare as numbers (s2 < s10)."""
    return tuple(int(t) if t.isdigit() else t for t in re.split(r"(\d+)", scene_id))


def unusable_reason(scene: Scene, domain: Domain) -> str | None:
    """Returns why `scene` cannot be a goal layout of `domain` (one of DROP_REASONS), or None."""
    if any(o.category not in domain.vocabulary for o in scene.objects):
        return "unknown_category"
    if any(o.width <= 0 or o.height <= 0 for o in scene.objects):
        return "nonpositive_size"
    if len(scene) < MIN_OBJECTS:
        return "too_few_objects"
    if len(scene) > domain.max_objects:
        return "too_many_objects"
    if out_of_workspace(scene, domain):
        return "outside_workspace"
    return None


@dataclass
class Sources:
    """The upstream tables of one domain, checked against each other."""

    prompts: pd.DataFrame
    tables: dict[str, pd.DataFrame]  # detections, refined, text_only
    paths: dict[str, Path] = field(default_factory=dict)


def read_sources(paths: Mapping[str, str | Path], domain: Domain) -> Sources:
    """Returns the prompts and source tables at `paths` (keys: prompts and SOURCE_SCHEMAS).

    Raises SchemaError naming the file and column (wrong schema) or the scene (NaN), and
    DatasetError when a table holds another domain, a repeated object index, or a scene whose
    split, prompt or seed differs from prompts.parquet: that is how a training scene derived from
    a test prompt would show.
    """
    paths = {k: Path(v) for k, v in paths.items()}
    prompts = read_table(paths["prompts"], PROMPTS_SCHEMA)
    if prompts["scene_id"].duplicated().any():
        dup = prompts.loc[prompts["scene_id"].duplicated(), "scene_id"].iloc[0]
        raise DatasetError(f"{paths['prompts']}: scene {dup} appears twice")
    # A train or val prompt that is a test prompt under another id (same text, same seed) would
    # give the same image and layout: the test scene would leak into training.
    keys = prompts.assign(held_out=prompts["split"] == "test").groupby(["prompt", "seed"])["held_out"].nunique()
    if (keys > 1).any():
        prompt, seed = keys[keys > 1].index[0]
        raise DatasetError(f"{paths['prompts']}: prompt {prompt!r} with seed {seed} is both a test and a training prompt")
    by_id = prompts.set_index("scene_id")
    tables = {}
    for name, schema in SOURCE_SCHEMAS.items():
        path = paths[name]
        df = read_table(path, schema)
        check_finite(df, path)
        _check_against_prompts(df, by_id, path, domain)
        tables[name] = df
    return Sources(prompts, tables, paths)


def _check_against_prompts(df: pd.DataFrame, prompts: pd.DataFrame, path: Path, domain: Domain) -> None:
    other = df.loc[df["domain"] != domain.name]
    if not other.empty:
        raise DatasetError(f"{path}: scene {other['scene_id'].iloc[0]} is of domain {other['domain'].iloc[0]!r}, "
                           f"not {domain.name!r}")
    dup = df.duplicated(["scene_id", "object_index"])
    if dup.any():
        raise DatasetError(f"{path}: scene {df.loc[dup, 'scene_id'].iloc[0]}: object_index repeated")
    bad_split = ~df["split"].isin(SPLITS)
    if bad_split.any():
        raise DatasetError(f"{path}: scene {df.loc[bad_split, 'scene_id'].iloc[0]}: "
                           f"split {df.loc[bad_split, 'split'].iloc[0]!r} is not one of {SPLITS}")
    scenes = df.drop_duplicates("scene_id")
    unknown = scenes.loc[~scenes["scene_id"].isin(prompts.index)]
    if not unknown.empty:
        raise DatasetError(f"{path}: scene {unknown['scene_id'].iloc[0]} is not in prompts.parquet")
    ref = prompts.loc[scenes["scene_id"]]
    for column in ("split", "prompt", "seed"):
        differs = scenes[column].to_numpy() != ref[column].to_numpy()
        if differs.any():
            row = scenes.loc[differs].iloc[0]
            raise DatasetError(
                f"{path}: scene {row['scene_id']}: {column} {row[column]!r} differs from prompts.parquet "
                f"({prompts.loc[row['scene_id'], column]!r})"
            )


@dataclass
class Assembly:
    """The three variant tables and what assembling them dropped or missed."""

    tables: dict[str, pd.DataFrame]
    chosen: dict[str, dict[str, list[Scene]]]  # variant -> split -> the scenes of its table
    dropped: dict[str, dict[str, int]]  # variant -> reason -> scenes (train and val candidates)
    candidates: dict[str, int]  # variant -> train and val scenes in its source
    shortfall: dict[str, dict[str, int]]  # variant -> split -> scenes missing from the sizes
    warnings: list[str]

    def scenes(self, variant: str, splits: Sequence[str] = SPLITS) -> list[Scene]:
        """Returns the scenes of a variant's splits, in table order."""
        return [s for split in splits for s in self.chosen[variant][split]]


def _source_scenes(df: pd.DataFrame, source: str) -> list[Scene]:
    """Returns the scenes of a source table, in scene-id order, with provenance in `meta`."""
    scenes = frame_to_scenes(df, ["prompt", "seed"] + [c for c in ("image_path", "removed", "moved") if c in df.columns]
                             + list(_BACKENDS[source]))
    for s in scenes:
        s.meta["backends"] = " ".join(f"{k}={s.meta.pop(k)}" for k in _BACKENDS[source])
        s.meta["source"] = source
    return sorted(scenes, key=lambda s: scene_order(s.id))


def _take_usable(scenes: Iterable[Scene], split: str, n: int, domain: Domain, dropped: Counter) -> list[Scene]:
    """Returns the first `n` usable scenes of `split`; counts the unusable ones of all of it."""
    kept = []
    for s in scenes:
        if s.meta["split"] != split:
            continue
        reason = unusable_reason(s, domain)
        if reason:
            dropped[reason] += 1
        elif len(kept) < n:
            kept.append(s)
    return kept


def assemble(sources: Sources, domain: Domain) -> Assembly:
    """Returns the variants of `domain` assembled from its checked source tables."""
    by_source = {name: _source_scenes(df, name) for name, df in sources.tables.items()}
    sizes = {"train": domain.sizes.train, "val": domain.sizes.val, "test": domain.sizes.test}
    tables, picked, dropped, candidates, shortfall, warnings = {}, {}, {}, {}, {}, []

    test_drops: Counter = Counter()
    test = _take_usable(by_source["refined"], "test", sizes["test"], domain, test_drops)
    test_ids = {s.id for s in test}
    for variant in VARIANTS:
        source = SOURCE_OF[variant]
        counts: Counter = Counter()
        chosen = {split: _take_usable(by_source[source], split, sizes[split], domain, counts) for split in ("train", "val")}
        chosen["test"] = test
        leaked = test_ids & {s.id for split in ("train", "val") for s in chosen[split]}
        if leaked:  # read_sources ties every split to prompts.parquet, so this cannot pass silently
            raise DatasetError(f"{variant}: test scene {sorted(leaked)[0]} is also a training scene")
        dropped[variant] = {r: counts[r] for r in DROP_REASONS}
        candidates[variant] = sum(1 for s in by_source[source] if s.meta["split"] in ("train", "val"))
        shortfall[variant] = {split: sizes[split] - len(chosen[split]) for split in SPLITS}
        for split in ("train", "val"):
            if shortfall[variant][split] > 0:
                warnings.append(f"warning: {domain.name} {variant}: {split} has {len(chosen[split])} usable scenes "
                                f"of {sizes[split]} wanted")
        frames = [_variant_frame(chosen[split], domain, variant, split) for split in SPLITS]
        tables[variant] = pd.concat(frames, ignore_index=True)
        picked[variant] = chosen
    dropped["test"] = {r: test_drops[r] for r in DROP_REASONS}
    if len(test) < sizes["test"]:  # one test split, shared by every variant: say it once
        warnings.append(f"warning: {domain.name} test (refined, in every variant): {len(test)} usable scenes "
                        f"of {sizes['test']} wanted")
    return Assembly(tables, picked, dropped, candidates, shortfall, warnings)


def _variant_frame(scenes: list[Scene], domain: Domain, variant: str, split: str) -> pd.DataFrame:
    columns = [c for c in PROVENANCE if c != "variant"]
    for s in scenes:
        for c in columns:
            s.meta.setdefault(c, "")
    df = scenes_to_frame(scenes, domain.name, split, columns)
    df.insert(len(df.columns), "variant", variant)
    return df[list(DATASET_SCHEMA)]


def write_dataset(assembly: Assembly, folder: Path) -> dict[str, Path]:
    """Returns the variant files written into `folder` (one parquet per variant)."""
    out = {}
    for variant, df in assembly.tables.items():
        out[variant] = folder / f"{variant}.parquet"
        write_table(df, out[variant], DATASET_SCHEMA)
    return out


def read_variant(path: str | Path) -> pd.DataFrame:
    """Returns a dataset variant file after checking its schema and its values are finite."""
    df = read_table(path, DATASET_SCHEMA)
    check_finite(df, path)
    return df


# ----------------------------------------------------------------------------- statistics


def layout_distance(a: Scene, b: Scene) -> float:
    """Returns the per-object RMS distance (m) between two layouts of the same categories.

    Objects are matched within each category by the assignment that minimises the total squared
    distance (Hungarian), so two forks are not compared crosswise.
    """
    sq = []
    for category in sorted(set(a.categories)):
        ia, ib = a.of_category(category), b.of_category(category)
        if len(ia) != len(ib):
            raise ValueError(f"scenes {a.id} and {b.id} hold different numbers of {category}")
        pa_, pb_ = a.positions()[ia], b.positions()[ib]
        cost = ((pa_[:, None, :] - pb_[None, :, :]) ** 2).sum(axis=2)
        r, c = linear_sum_assignment(cost)
        sq.extend(cost[r, c])
    return float(np.sqrt(np.mean(sq)))


_MAX_PERMUTED = 5  # categories with more objects than this are matched by linear_sum_assignment, pair by pair


def _group_distances(members: Sequence[Scene]) -> np.ndarray:
    """Returns layout_distance(members[i], members[j]) for every pair i < j (np.triu_indices
    order) of scenes with one multiset of categories, in arrays: per category, the matching of
    the least total squared distance is the best of its objects' permutations, which is what
    the Hungarian method of layout_distance finds."""
    i, j = np.triu_indices(len(members), k=1)
    per_object = []
    for category in sorted(set(members[0].categories)):
        pos = np.stack([m.positions()[m.of_category(category)] for m in members])  # (scenes, m, 2)
        a, b = pos[i], pos[j]
        m = pos.shape[1]
        if m == 1:
            per_object.append(((a - b) ** 2).sum(axis=2))
        elif m <= _MAX_PERMUTED:
            perms = np.array(list(itertools.permutations(range(m))))  # (m!, m)
            sq = ((a[:, None, :, :] - b[:, perms, :]) ** 2).sum(axis=3)  # (pairs, m!, m)
            best = sq.sum(axis=2).argmin(axis=1)
            per_object.append(sq[np.arange(len(i)), best])
        else:
            rows = []
            for pa_, pb_ in zip(a, b):
                cost = ((pa_[:, None, :] - pb_[None, :, :]) ** 2).sum(axis=2)
                r, c = linear_sum_assignment(cost)
                rows.append(cost[r, c])
            per_object.append(np.array(rows).reshape(len(i), m))
    return np.sqrt(np.concatenate(per_object, axis=1).mean(axis=1))


def diversity(scenes: Sequence[Scene]) -> tuple[float | None, int]:
    """Returns (mean pairwise layout distance in metres, number of pairs) over scenes with the
    same multiset of categories; (None, 0) when no two scenes share one."""
    groups: dict[tuple, list[Scene]] = defaultdict(list)
    for s in scenes:
        groups[tuple(sorted(s.categories))].append(s)
    total, pairs = 0.0, 0
    for members in groups.values():
        if len(members) > 1:
            d = _group_distances(members)
            total += float(d.sum())
            pairs += len(d)
    return (total / pairs if pairs else None, pairs)


# How near an object's yaw must be to its orientation rule's to count as keeping the convention
# (`within_10deg_rate`; issue 30's measure, whatever each rule's own tolerance).
NEAR_CONVENTION = math.radians(10.0)


def _rate(hits: int, n: int) -> float | None:
    return hits / n if n else None


def layout_statistics(scenes: Sequence[Scene], domain: Domain) -> dict:
    """Returns counts, objects per scene, rule rates, overlap and diversity of `scenes`.

    `rules.<label>` is the share of the scenes where the rule applies that keep it (likewise
    `orientation_rules.<label>`, each within its tolerance); `within_10deg_rate` the share of the
    objects under an orientation rule that lie within 10 degrees of its yaw (modulo symmetry);
    `handedness_rate` the share of scenes keeping every side rule; `functional_accuracy` the share
    keeping every applicable rule (lvdiffusor.functional.is_functional).
    """
    sizes = [len(s) for s in scenes]
    kept: Counter = Counter()
    applies: Counter = Counter()
    side_labels = {r.label() for r in domain.rules if r.is_side}
    functional = handed = no_overlap = outside = 0
    turned, near = 0, 0  # objects under an orientation rule, and those within 10 degrees of its yaw
    for s in tqdm(scenes, desc=f"statistics {domain.name}", disable=None, leave=False):
        results = check_rules(s, domain)
        for label, ok in results.items():
            applies[label] += 1
            kept[label] += ok
        for label, ok in check_orientation(s, domain).items():
            applies[label] += 1
            kept[label] += ok
        for rule, objs, anchor in orientation_cases(s, domain):
            sym = domain.symmetry(rule.object)
            errors = [rule.yaw_error(s.objects[i], anchor, domain.handedness, sym) for i in objs]
            turned += len(errors)
            near += sum(e <= NEAR_CONVENTION + 1e-12 for e in errors)
        functional += all(results.values())
        handed += all(ok for label, ok in results.items() if label in side_labels)
        no_overlap += not has_collision(s, domain)
        outside += out_of_workspace(s, domain)
    div, pairs = diversity(scenes)
    n = len(scenes)
    return {
        "scenes": n,
        "objects_per_scene": {"mean": float(np.mean(sizes)) if sizes else None,
                              "min": min(sizes, default=None), "max": max(sizes, default=None)},
        "category_counts": {c: sum(s.categories.count(c) for s in scenes) for c in domain.categories},
        "rules": {r.label(): _rate(kept[r.label()], applies[r.label()]) for r in domain.rules},
        "orientation_rules": {r.label(): _rate(kept[r.label()], applies[r.label()]) for r in domain.orientation_rules},
        "within_10deg_rate": _rate(near, turned),
        "functional_accuracy": _rate(functional, n),
        "handedness_rate": _rate(handed, n),
        "no_overlap_rate": _rate(no_overlap, n),
        "out_of_workspace_rate": _rate(outside, n),
        "diversity_m": div,
        "diversity_pairs": pairs,
    }


def dataset_statistics(assembly: Assembly, domain: Domain) -> dict:
    """Returns the DVC metrics of a domain's dataset (reports/domains/D/dataset.json).

    Per variant, the figures describe its training data (train and val scenes, the test scenes
    being the same in every variant and described once under `test`). `source_out_of_workspace_rate`
    is the share of the source's train and val scenes dropped for leaving the workspace.
    """
    out: dict = {"variants": {}, "shortfall": assembly.shortfall, "dropped": assembly.dropped}
    for variant in VARIANTS:
        stats = layout_statistics(assembly.scenes(variant, ("train", "val")), domain)
        df = assembly.tables[variant]
        stats["split_scenes"] = {s: int(df.loc[df["split"] == s, "scene_id"].nunique()) for s in SPLITS}
        stats["source_scenes"] = assembly.candidates[variant]
        stats["source_out_of_workspace_rate"] = _rate(assembly.dropped[variant]["outside_workspace"],
                                                      assembly.candidates[variant])
        out["variants"][variant] = stats
    out["test"] = layout_statistics(assembly.scenes(FULL, ("test",)), domain)
    return out


def summary_line(stats: dict, domain: Domain) -> str:
    """Returns the one-line summary of a dataset: scenes and rule rates per variant."""
    parts = []
    for variant, s in stats["variants"].items():
        sp = s["split_scenes"]
        div = "n/a" if s["diversity_m"] is None else f"{s['diversity_m']:.3f} m"
        rs = "n/a" if s["functional_accuracy"] is None else f"{s['functional_accuracy']:.2f}"
        parts.append(f"{variant} {sp['train']}/{sp['val']}/{sp['test']} functional {rs} div {div}")
    return f"dataset {domain.name}: " + "; ".join(parts)


class _Figures(BaseModel):
    # Strict: a count is an int (not "10", not true), a rate a number or null, as the stage writes them.
    model_config = ConfigDict(strict=True)


class _SplitScenes(_Figures):
    train: int
    val: int
    test: int


class _PerScene(_Figures):
    mean: float | None
    min: int | None
    max: int | None


class _VariantFigures(_Figures):
    split_scenes: _SplitScenes
    objects_per_scene: _PerScene
    handedness_rate: float | None
    functional_accuracy: float | None
    no_overlap_rate: float | None
    source_scenes: int
    diversity_m: float | None
    within_10deg_rate: float | None = None  # absent from a dataset.json of before orientation


class _DatasetFigures(_Figures):
    variants: dict[str, _VariantFigures]
    dropped: dict[str, dict[str, int]]


def check_statistics(stats: object, where: str | Path) -> dict:
    """Returns `stats` (what json.loads gave of the dataset.json at `where`) after checking it
    holds what statistics_table reads; else raises DatasetError naming the file and the field."""
    try:
        _DatasetFigures.model_validate(stats)
    except ValidationError as err:
        first = err.errors()[0]
        loc = ".".join(str(p) for p in first["loc"]) or "(top level)"
        raise DatasetError(f"{where}: not the dataset statistics the dataset stage writes: {loc}: {first['msg']}") from None
    missing = [v for v in stats["variants"] if v not in stats["dropped"]]  # type: ignore[index]
    if missing:
        raise DatasetError(f"{where}: not the dataset statistics the dataset stage writes: dropped.{missing[0]}: "
                           "Field required")
    return stats  # type: ignore[return-value]


def statistics_table(stats_by_domain: Mapping[str, dict]) -> str:
    """Returns a Markdown table of the per-variant figures of each domain's dataset.json
    (each checked by check_statistics)."""
    def pct(v: float | None) -> str:
        return "n/a" if v is None else f"{100 * v:.0f}%"

    lines = ["| domain | variant | train/val/test | objects/scene | handedness | functional accuracy | no overlap | "
             "yaw within 10° of its rule | dropped (source) | diversity (m) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, stats in stats_by_domain.items():
        for variant, s in stats["variants"].items():
            sp, ops = s["split_scenes"], s["objects_per_scene"]
            dropped = sum(stats["dropped"][variant].values())
            div = "n/a" if s["diversity_m"] is None else f"{s['diversity_m']:.3f}"
            mean = "n/a" if ops["mean"] is None else f"{ops['mean']:.1f} ({ops['min']}-{ops['max']})"
            lines.append(f"| {name} | {variant} | {sp['train']}/{sp['val']}/{sp['test']} | {mean} | "
                         f"{pct(s['handedness_rate'])} | {pct(s['functional_accuracy'])} | {pct(s['no_overlap_rate'])} | "
                         f"{pct(s.get('within_10deg_rate'))} | {dropped} of {s['source_scenes']} | {div} |")
    return "\n".join(lines)


__all__ = [
    "VARIANTS", "DATASET_SCHEMA", "SOURCE_SCHEMAS", "DROP_REASONS", "MIN_OBJECTS", "DatasetError",
    "Assembly", "Sources", "assemble", "read_sources", "write_dataset", "read_variant", "unusable_reason",
    "layout_distance", "diversity", "layout_statistics", "dataset_statistics", "summary_line", "scene_order",
    "statistics_table", "check_statistics",
]
