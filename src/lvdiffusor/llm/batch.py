"""The LLM stages' work over many scenes: the tables they write, and their figures.

`refine_scenes` refines every detected scene; `layout_prompts` asks for a layout of every
prompt's object list (the w/o-VLM ablation). Both return a `Batch`: the accepted scenes, the
rejections with their reasons, the transcript records and the metrics of reports/domains/D/*.json.
`write_outputs` and `summary_line` serve both stages.
"""

from __future__ import annotations

import json
import math
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import pandas as pd
from tqdm import tqdm

from lvdiffusor.data import (  # noqa: F401  (re-exported: the stages import them from here)
    DETECTIONS_SCHEMA,
    LAYOUT_SCHEMA,
    REFINED_SCHEMA,
    REJECTIONS_SCHEMA,
    TEXT_ONLY_SCHEMA,
    SchemaError,
    scenes_to_frame,
    write_table,
)
from lvdiffusor.domains import Domain
from lvdiffusor.functional import check_orientation, check_rules, has_collision, is_functional, out_of_workspace
from lvdiffusor.io import write_json, write_text
from lvdiffusor.llm.refine import Outcome, Refiner, dump_transcript
from lvdiffusor.names import LAYOUT, REFINE
from lvdiffusor.scene import Scene, SceneObject
from lvdiffusor.workers import map_tasks, resolve_workers

DETECTION_META = ["prompt", "seed", "image_path", "vlm", "detector"]


def check_sizes(df: pd.DataFrame, path: Any) -> None:
    """Raises SchemaError naming the scene and column of the first box without a positive size."""
    for column in ("width", "height"):
        bad = ~(df[column].to_numpy(dtype=np.float64) > 0)
        if bad.any():
            row = df[bad].iloc[0]
            raise SchemaError(f"{path}: scene {row['scene_id']}: column {column!r} must be positive, got {row[column]}")


def _extra(schema: dict) -> list[str]:
    return list(schema)[len(LAYOUT_SCHEMA):]


# The Refiner's task behind each stage, which names its answer cache folder.
TASKS = {"refine": REFINE, "imagine_text_only": LAYOUT}  # stage -> the LLM task it asks


@dataclass
class Batch:
    """The outcomes of one stage run, in input order."""

    stage: str  # a key of TASKS
    domain: str
    outcomes: list[Outcome] = field(default_factory=list)
    inputs: list[Scene] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def scenes(self) -> list[Scene]:
        return [o.scene for o in self.outcomes if o.scene is not None]

    def frame(self, schema: dict) -> pd.DataFrame:
        """Returns the accepted scenes in long format with the schema's provenance columns."""
        split = {s.id: str(s.meta["split"]) for s in self.scenes}
        return scenes_to_frame(self.scenes, self.domain, split, _extra(schema))

    def rejections(self) -> pd.DataFrame:
        """Returns one row per rejected scene: scene_id, domain, stage, reason."""
        rows = [
            {"scene_id": o.scene_id, "domain": self.domain, "stage": self.stage, "reason": o.reason}
            for o in self.outcomes
            if o.scene is None
        ]
        return pd.DataFrame(rows, columns=list(REJECTIONS_SCHEMA))

    def transcript(self) -> list[dict[str, Any]]:
        return [r for o in self.outcomes for r in o.transcript]

    def metrics(self, domain: Domain) -> dict[str, Any]:
        """Returns the stage's figures: counts, rejections by reason, re-asks, cache, quality."""
        accepted = self.scenes
        n = len(self.outcomes)
        reasons = Counter(_reason_kind(o.reason) for o in self.outcomes if o.scene is None)
        moved = [d for o in self.outcomes if o.scene is not None for d in o.displacement()]
        m: dict[str, Any] = {
            "scenes_in": n,
            "accepted": len(accepted),
            "rejected": n - len(accepted),
            "rejected_by_reason": dict(sorted(reasons.items())),
            "reasks": int(sum(o.reasks for o in self.outcomes)),
            "scenes_reasked": int(sum(o.reasks > 0 for o in self.outcomes)),
            "cache_hits": int(sum(o.cache_hit for o in self.outcomes)),
            "cache_misses": int(sum(not o.cache_hit for o in self.outcomes)),
            "functional_accuracy": _rate(accepted, lambda s: is_functional(s, domain)),
            "collision_rate": _rate(accepted, lambda s: has_collision(s, domain)),
            "out_of_workspace_rate": _rate(accepted, lambda s: out_of_workspace(s, domain)),
            "mean_objects": _mean([len(s) for s in accepted]),
            "seconds_per_scene": round(self.seconds / n, 5) if n else None,
        }
        if self.stage == "refine":
            m["refined"] = m["accepted"]
            m["mean_objects_removed"] = _mean([len(o.removed) for o in self.outcomes if o.scene is not None])
            m["mean_displacement_m"] = _mean(moved)
            m["detected_functional_accuracy"] = _rate(self.inputs, lambda s: is_functional(s, domain))
            m["detected_collision_rate"] = _rate(self.inputs, lambda s: has_collision(s, domain))
            m["rules"] = rule_keeping(self.inputs, [o.scene for o in self.outcomes], domain)
            m["orientation_rules"] = rule_keeping(self.inputs, [o.scene for o in self.outcomes], domain, orientation=True)
        return m


def rule_keeping(before: Sequence[Scene], after: Sequence[Scene | None], domain: Domain,
                 orientation: bool = False) -> dict[str, dict[str, Any]]:
    """Returns, per functional rule (in the domain's order), how the scenes kept it before and
    after refinement: `detected_scenes` / `detected_kept`, the scenes it applies to among the
    inputs and the share that keep it; `refined_scenes` / `refined_kept`, the same among the
    accepted outputs; `broken` the accepted scenes whose input broke it, and `repaired` the
    share of those whose output keeps it (None where none broke it). `after[i]` is the output
    of `before[i]`, None where the scene was rejected. With `orientation`, the same of the
    orientation rules (functional.check_orientation)."""
    rules, check = (domain.orientation_rules, check_orientation) if orientation else (domain.rules, check_rules)
    rows: dict[str, dict[str, list[bool]]] = {r.label(): {"before": [], "after": [], "repaired": []} for r in rules}
    for src, out in zip(before, after, strict=True):
        kept_before = check(src, domain)
        kept_after = check(out, domain) if out is not None else {}
        for label, ok in kept_before.items():
            rows[label]["before"].append(ok)
            if not ok and label in kept_after:
                rows[label]["repaired"].append(kept_after[label])
        for label, ok in kept_after.items():
            rows[label]["after"].append(ok)
    return {
        label: {
            "detected_scenes": len(r["before"]),
            "detected_kept": _mean(r["before"]),
            "refined_scenes": len(r["after"]),
            "refined_kept": _mean(r["after"]),
            "broken": len(r["repaired"]),
            "repaired": _mean(r["repaired"]),
        }
        for label, r in rows.items()
    }


def _reason_kind(reason: str | None) -> str:
    # "missing required object: fork" -> counted per object; long validation errors by their head.
    text = reason or "unknown"
    if text.startswith("invalid answer"):
        return "invalid answer"
    return text


def _mean(values: Sequence[float]) -> float | None:
    return round(float(np.mean(values)), 5) if len(values) else None


def _rate(scenes: Sequence[Scene], test) -> float | None:
    return round(sum(bool(test(s)) for s in scenes) / len(scenes), 5) if scenes else None


def refine_scenes(refiner: Refiner, scenes: Sequence[Scene], desc: str = "refine") -> Batch:
    """Returns the Batch of refining each detected scene (one fresh exchange per scene)."""
    batch = Batch("refine", refiner.domain.name, inputs=list(scenes))
    batch.outcomes, batch.seconds = answer_all(refiner, _refine_one, list(scenes), desc)
    return batch


def answer_all(refiner: Refiner, answer: Callable[[Refiner, Any], Outcome], items: Sequence[Any],
               desc: str) -> tuple[list[Outcome], float]:
    """Returns [answer(refiner, item) for item in items] and the seconds they took, summed over the
    processes that answered them: refiner.workers processes (lvdiffusor.workers), each given
    contiguous chunks of the items, or this one. Each answer is seeded by its request alone and
    each cache entry is its own file, so the outcomes are the same with any number of processes.
    Fewer than MIN_PARALLEL items are answered here: starting the processes would take longer.
    `answer` must be a module-level function (it is pickled by reference, with the refiner)."""
    n = resolve_workers(refiner.workers, len(items)) if len(items) >= MIN_PARALLEL else 1
    if n == 1:
        t0 = time.perf_counter()
        outcomes = [answer(refiner, item) for item in tqdm(items, desc=desc, disable=None, unit="scene")]
        return outcomes, time.perf_counter() - t0
    size = max(1, math.ceil(len(items) / (CHUNKS_PER_WORKER * n)))
    chunks = [(refiner, answer, items[k : k + size]) for k in range(0, len(items), size)]
    done = map_tasks(_answer_chunk, chunks, n, desc=f"{desc} ({len(items)} scenes in {len(chunks)} chunks)")
    return [o for outcomes, _ in done for o in outcomes], sum(seconds for _, seconds in done)


MIN_PARALLEL = 32
CHUNKS_PER_WORKER = 4  # chunks enough that the processes end together, few enough that each pickles little


def _answer_chunk(task: tuple) -> tuple[list[Outcome], float]:
    """The outcomes of one chunk of answer_all() and the seconds they took, in a worker process."""
    refiner, answer, items = task
    t0 = time.perf_counter()
    outcomes = [answer(refiner, item) for item in items]
    return outcomes, time.perf_counter() - t0


def _refine_one(refiner: Refiner, scene: Scene) -> Outcome:
    return refiner.refine(scene)


def _layout_one(refiner: Refiner, item: tuple[str, list[SceneObject], dict]) -> Outcome:
    return refiner.layout_from_objects(*item)


def text_only_objects(requested: dict[str, int], domain: Domain, seed: int) -> list[SceneObject]:
    """Returns the objects a prompt requests, without positions, sizes drawn inside the
    vocabulary ranges: a generator seeded with the prompt's seed draws width then height,
    uniformly, per object, in the order of `requested` (the prompt's order)."""
    rng = np.random.default_rng(seed)
    objects = []
    for category, count in requested.items():
        spec = domain.vocabulary[category]
        for _ in range(int(count)):
            objects.append(SceneObject(category, float(rng.uniform(*spec.width)), float(rng.uniform(*spec.height))))
    return objects


def requested_of(row: Any, domain: Domain, where: str) -> dict[str, int]:
    """Returns the {category: count} of a prompts row, or raises SchemaError naming the scene."""
    try:
        requested = json.loads(row.requested)
        ok = isinstance(requested, dict) and all(isinstance(v, int) and v > 0 for v in requested.values())
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise SchemaError(f"{where}: scene {row.scene_id}: column 'requested' is not a JSON object of positive counts")
    unknown = [c for c in requested if c not in domain.vocabulary]
    if unknown:
        raise SchemaError(f"{where}: scene {row.scene_id}: requested {unknown[0]!r} is not in the vocabulary of {domain.name}")
    return requested


def layout_prompts(refiner: Refiner, prompts: pd.DataFrame, where: str = "prompts.parquet", desc: str = "text-only") -> Batch:
    """Returns the Batch of asking for a layout of each prompt's objects, with no image."""
    domain = refiner.domain
    batch = Batch("imagine_text_only", domain.name)
    items = []
    for row in prompts.itertuples(index=False):
        objects = text_only_objects(requested_of(row, domain, where), domain, int(row.seed))
        meta = {"prompt": row.prompt, "seed": int(row.seed), "split": row.split, "domain": domain.name}
        items.append((str(row.scene_id), objects, meta))
    batch.outcomes, batch.seconds = answer_all(refiner, _layout_one, items, desc)
    return batch



def write_outputs(batch: Batch, refiner: Refiner, schema: dict, table: Path, transcripts: Path, report: Path,
                  rejections: Path | None = None) -> dict[str, Any]:
    """Returns the stage's metrics after writing its table (and rejections), its transcripts and
    its report, each atomically."""
    write_table(batch.frame(schema), table, schema)
    if rejections is not None:
        write_table(batch.rejections(), rejections, REJECTIONS_SCHEMA)
    write_text(transcripts, dump_transcript(batch.transcript()))
    # The cache folder is a DVC output: it must exist even when no answer was stored.
    cache = refiner.caches[TASKS[batch.stage]].folder
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
    metrics = batch.metrics(refiner.domain) | {"llm": refiner.backend.label, "model": refiner.backend.model}
    write_json(report, metrics)
    return metrics


def summary_line(stage: str, domain: str, m: dict[str, Any]) -> str:
    """Returns the one line printed at the end of an LLM stage, from its metrics."""
    reasons = ", ".join(f"{n} {r}" for r, n in m["rejected_by_reason"].items()) or "none"
    func = "n/a" if m["functional_accuracy"] is None else f"{m['functional_accuracy']:.3f}"
    if stage == "refine":
        done = f"{m['scenes_in']} scenes, {m['refined']} refined"
        disp = "n/a" if m["mean_displacement_m"] is None else f"{m['mean_displacement_m']:.3f} m"
        tail = f"; mean displacement {disp}"
    else:
        done, tail = f"{m['scenes_in']} object lists, {m['accepted']} laid out", ""
    return (
        f"{stage} {domain} ({m['llm']}): {done}, {m['rejected']} rejected ({reasons}); {m['reasks']} re-asks; "
        f"cache {m['cache_hits']} hits, {m['cache_misses']} misses; functional {func}{tail}"
    )
