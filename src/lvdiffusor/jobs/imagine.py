"""Running a VLM over a table of prompts: images to a folder, what was drawn, what failed.

Stage `imagine`: the VLM draws one top-down image per prompt of a domain.

The backend is the Hydra group `vlm` (procedural by default, sdxl as an optional extra).
Reads data/D/prompts.parquet; writes data/D/images/<scene_id>.png (the folder is swapped in
whole), data/D/vlm_truth.parquet (what a procedural VLM drew, read only to score the
detector; empty for a real model) and reports/domains/D/imagine.json.
"""

from __future__ import annotations

import collections
import contextlib
import json
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, NamedTuple, Sequence

import pandas as pd
from PIL import Image
from tqdm import tqdm

from lvdiffusor.config import to_dict
from lvdiffusor.data import LAYOUT_SCHEMA, PROMPTS_SCHEMA, SchemaError, read_table, scenes_to_frame, write_table
from lvdiffusor.domains import Domain
from lvdiffusor.errors import LvdError
from lvdiffusor.io import BusyError, atomic_dir, write_json
from lvdiffusor.jobs.pipeline import StageContext, stage_main
from lvdiffusor.jobs.sharding import Shard, finish, merge_files, merge_metrics, merge_tables, shard_folders
from lvdiffusor.jobs.tracking import stage_run
from lvdiffusor.paths import Paths
from lvdiffusor.scene import Scene
from lvdiffusor.vlm import make_vlm
from lvdiffusor.vlm.base import GeneratedImage, Vlm, VlmError, VlmSetupError


@dataclass
class ImagineRun:
    """The outcome of drawing a table of prompts."""

    truth: list[Scene] = field(default_factory=list)  # what the renderer drew, when it says
    images: int = 0
    failures: dict[str, str] = field(default_factory=dict)  # scene_id -> reason
    mistakes: collections.Counter = field(default_factory=collections.Counter)
    seconds: float = 0.0

    @property
    def images_per_s(self) -> float:
        return self.images / self.seconds if self.seconds > 0 else 0.0

    def metrics(self) -> dict:
        """Returns the numbers of reports/domains/D/imagine.json."""
        return {
            "images": self.images,
            "failures": len(self.failures),
            "seconds": round(self.seconds, 3),
            "images_per_s": round(self.images_per_s, 2),
            "mistakes": {k: int(v) for k, v in sorted(self.mistakes.items())},
        }


MIN_PER_WORKER = 32  # images per worker process below which starting one costs more than it saves


def imagine_prompts(vlm: Vlm, prompts: pd.DataFrame, folder: Path, batch_size: int = 16, desc: str = "imagine") -> ImagineRun:
    """Returns the run after drawing every prompt row to folder/<scene_id>.png.

    A scene whose image cannot be generated is reported on stderr by its id, skipped and
    counted. Nothing else is skipped: an image that cannot be written (a full disk) stops the
    run with an OSError naming the file, and so does a backend that cannot start at all
    (VlmSetupError) or that generates no image from any prompt (VlmError).
    """
    from lvdiffusor.workers import map_tasks, resolve_workers

    run = ImagineRun()
    rows = [_Row(str(a), str(b), int(c)) for a, b, c in prompts[["scene_id", "prompt", "seed"]].itertuples(index=False)]
    batches = [rows[k : k + batch_size] for k in range(0, len(rows), batch_size)]
    # A backend whose class says `parallel = True` (a pure function of prompt and seed, e.g. the
    # procedural VLM) draws its batches in worker processes, with the same images.
    workers = resolve_workers(0, min(len(batches), len(rows) // MIN_PER_WORKER)) if getattr(type(vlm), "parallel", False) else 1
    start = time.perf_counter()
    with tqdm(total=len(rows), desc=desc, unit="img", disable=None) as bar:
        def collect(i: int, outcomes: list) -> None:
            for row, result in zip(batches[i], outcomes):
                if isinstance(result, str):
                    run.failures[row.scene_id] = result
                    tqdm.write(f"imagine: scene {row.scene_id}: skipped: {result}", file=sys.stderr)
                else:
                    mistakes, truth = result
                    run.images += 1
                    run.mistakes.update(mistakes)
                    if truth is not None:
                        run.truth.append(Scene(row.scene_id, list(truth)))
                bar.update(1)

        if workers > 1:
            done = map_tasks(_draw_batch, [(vlm, b, folder) for b in batches], workers, desc=None)
            for i, outcomes in enumerate(done):
                collect(i, outcomes)
        else:
            for i, b in enumerate(batches):
                collect(i, _draw_batch((vlm, b, folder)))
    run.seconds = time.perf_counter() - start
    if rows and not run.images:
        first = next(iter(run.failures.items()))
        raise VlmError(f"{vlm.name} generated no image from {len(rows)} prompts; the first failure: scene {first[0]}: {first[1]}")
    return run


class _Row(NamedTuple):
    scene_id: str
    prompt: str
    seed: int


def _draw_batch(task: tuple[Vlm, list, Path]) -> list:
    """Draws and saves one batch; returns per row the failure reason or (mistakes, truth)."""
    vlm, batch, folder = task
    out: list = []
    for row, result in zip(batch, _generate(vlm, batch)):
        if isinstance(result, GeneratedImage):
            _save(result, folder / f"{row.scene_id}.png", row.scene_id)
            out.append((list(result.mistakes), None if result.truth is None else list(result.truth)))
        else:
            out.append(result)
    return out


def _generate(vlm: Vlm, batch) -> list[GeneratedImage | str]:
    """Returns the images of a batch; when the batch fails, each scene is tried on its own."""
    if len(batch) == 1:
        return [_one(vlm, batch[0])]
    try:
        out = vlm.generate([r.prompt for r in batch], [int(r.seed) for r in batch])
    except VlmSetupError:
        raise
    except (LvdError, ValueError, RuntimeError, OSError):
        out = None
    if out is not None and len(out) == len(batch):
        return list(out)
    return [_one(vlm, r) for r in batch]


def _one(vlm: Vlm, row) -> GeneratedImage | str:
    try:
        return vlm.generate([row.prompt], [int(row.seed)])[0]
    except VlmSetupError:
        raise
    except (LvdError, ValueError, RuntimeError, OSError) as err:
        return f"{type(err).__name__}: {err}"


def _save(image: GeneratedImage, path: Path, scene_id: str) -> None:
    """Writes the image as a PNG; an OSError names the file, an image PIL cannot encode the scene."""
    try:
        # Fast deflate: the noise of a photo hardly compresses, and level 1 is 5x faster than 6.
        image.image.save(path, format="PNG", compress_level=1)
    except (OSError, ValueError) as err:
        path.unlink(missing_ok=True)  # no half-written PNG for the detector to choke on
        if isinstance(err, OSError) and err.errno is not None:
            raise OSError(err.errno, os.strerror(err.errno), str(path)) from None
        raise VlmError(f"scene {scene_id}: the image cannot be saved as PNG: {err}") from None


def contact_sheet(files: Sequence[Path], columns: int = 3, gap: int = 4) -> Image.Image:
    """Returns the images of `files` tiled in a grid, in order (a glance at what was drawn)."""
    if not files:
        raise ValueError("a contact sheet needs at least one image")
    images = []
    for f in files:
        with Image.open(f) as im:
            images.append(im.convert("RGB"))
    w = max(im.width for im in images)
    h = max(im.height for im in images)
    rows = -(-len(images) // columns)
    sheet = Image.new("RGB", (columns * w + (columns - 1) * gap, rows * h + (rows - 1) * gap), (255, 255, 255))
    for k, im in enumerate(images):
        sheet.paste(im, ((k % columns) * (w + gap), (k // columns) * (h + gap)))
    return sheet


SAMPLE_IMAGES = 9  # shown in MLflow as one contact sheet


def read_prompts(domain: Domain, paths: Paths):
    """Returns the domain's prompt table after checking it belongs to the domain."""
    prompts = read_table(paths.prompts, PROMPTS_SCHEMA)
    wrong = prompts[prompts["domain"] != domain.name]
    if len(wrong):
        raise SchemaError(f"{paths.prompts}: scene {wrong['scene_id'].iloc[0]} belongs to domain "
                          f"{wrong['domain'].iloc[0]!r}, not {domain.name!r}")
    if prompts["scene_id"].duplicated().any():
        twice = prompts["scene_id"][prompts["scene_id"].duplicated()].iloc[0]
        raise SchemaError(f"{paths.prompts}: scene id {twice!r} appears twice")
    return prompts


def imagine(vlm_cfg: dict, domain: Domain, paths: Paths, shard: Shard | None = None) -> ImagineRun:
    """Returns the run after writing the images, the VLM's truth table and imagine.json.

    With a shard, only its scenes are drawn, into the shard's folder (merged later).
    """
    prompts = read_prompts(domain, paths)
    out = shard.folder(paths.data, "imagine") if shard else None
    if shard:
        prompts = shard.select(prompts)
    vlm = make_vlm(vlm_cfg, domain)
    batch = int(vlm_cfg.get("batch_size") or 16)
    split = dict(zip(prompts["scene_id"], prompts["split"]))
    # The truth table is written before the images are swapped in: a failed write of either
    # keeps the previous images.
    with _images_dir(out / "images" if out else paths.images, domain) as folder:
        run = imagine_prompts(vlm, prompts, folder, batch_size=batch, desc=f"imagine {domain.name}")
        write_table(scenes_to_frame(run.truth, domain.name, split), out / "vlm_truth.parquet" if out else paths.vlm_truth,
                    LAYOUT_SCHEMA)
    metrics = {"vlm": vlm.name, **run.metrics()}
    finish(out, metrics) if out else write_json(paths.domain_reports.imagine, metrics)
    return run


@contextlib.contextmanager
def _images_dir(path: Path, domain: Domain) -> Iterator[Path]:
    """atomic_dir(path); while another imagine run writes the folder, one line saying so."""
    try:
        with atomic_dir(path) as folder:
            yield folder
    except BusyError as err:
        raise LvdError(f"another imagine run of domain {domain.name} (pid {err.pid}) is writing {err.path}; "
                       "wait for it to end or stop it") from None


def merge(domain: Domain, paths: Paths, count: int) -> dict:
    """Returns the merged metrics after joining `count` shards into the stage's outputs."""
    parts = shard_folders(paths.data, "imagine", count)
    order = list(read_prompts(domain, paths)["scene_id"])
    with _images_dir(paths.images, domain) as folder:
        merge_files([p / "images" for p in parts], folder, "*.png")
    merge_tables([p / "vlm_truth.parquet" for p in parts], LAYOUT_SCHEMA, order, paths.vlm_truth)
    metrics = merge_metrics([json.loads((p / "shard.json").read_text()) for p in parts])
    metrics["images_per_s"] = round(metrics["images"] / metrics["seconds"], 2) if metrics["seconds"] else 0.0
    write_json(paths.domain_reports.imagine, {**metrics, "shards": count})
    return metrics


def log_samples(run, paths: Paths) -> None:
    """Logs a contact sheet of the first images to MLflow (not a DVC output: a glance only)."""
    files = sorted(paths.images.glob("*.png"))[:SAMPLE_IMAGES]
    if not files:
        return
    with tempfile.TemporaryDirectory() as tmp:
        sheet = Path(tmp) / "imagine_samples.png"
        contact_sheet(files).save(sheet)
        run.log_artifact(sheet, artifact_path="figures")


def add_arguments(p) -> None:
    p.add_argument("--shard", default=None, help="draw only shard i/n of the scenes (also the param `shard`)")
    p.add_argument("--merge", type=int, default=None, metavar="N", help="merge N finished shards into the outputs")


def main() -> None:
    def body(ctx: StageContext) -> None:
        assert ctx.domain is not None and ctx.paths is not None
        if ctx.args.merge:
            m = merge(ctx.domain, ctx.paths, ctx.args.merge)
            print(f"imagine {ctx.domain.name}: merged {ctx.args.merge} shards, {m['images']} images -> {ctx.paths.images}")
            return
        shard = Shard.parse(ctx.args.shard or ctx.params.get("shard"))
        cfg = to_dict(ctx.params.vlm)
        with stage_run("imagine", ctx.domain.name, ctx.params, extra={"shard": str(shard)}) as run:
            result = imagine(cfg, ctx.domain, ctx.paths, shard)
            run.log_metrics(result.metrics())
            if not shard:
                run.log_artifact(ctx.paths.domain_reports.imagine)
                log_samples(run, ctx.paths)
        mistakes = ", ".join(f"{k} {v}" for k, v in sorted(result.mistakes.items())) or "none"
        where = shard.folder(ctx.paths.data, "imagine") if shard else ctx.paths.images
        print(
            f"imagine {ctx.domain.name}: {result.images} images with vlm={cfg['name']} "
            f"({len(result.failures)} failed) in {result.seconds:.1f} s, {result.images_per_s:.1f} images/s; "
            f"injected mistakes: {mistakes} -> {where}"
        )

    stage_main("imagine", body, add_arguments=add_arguments)


if __name__ == "__main__":
    main()
