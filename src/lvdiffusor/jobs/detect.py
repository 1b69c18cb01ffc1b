"""Running a detector over the image files of a domain: unreadable files are reported by name,
skipped and counted; images with no detections are counted too.

Stage `detect`: finds the objects of each generated image of a domain with the detector the
Hydra group `detector` names, and measures it against what the procedural VLM drew.

Reads data/D/images/*.png and data/D/prompts.parquet (provenance: prompt, seed, split), and
data/D/vlm_truth.parquet only to score the detector. Writes data/D/detections.parquet,
reports/domains/D/detect.json (precision, recall and category accuracy, in total and per drawn
category with what each was read as; the yaw errors) and reports/domains/D/detections_overlay.png.
"""

from __future__ import annotations

import io
import json
import os
import stat
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from PIL import Image, UnidentifiedImageError
from tqdm import tqdm

from lvdiffusor.config import to_dict
from lvdiffusor.data import (
    DETECTIONS_SCHEMA,
    LAYOUT_SCHEMA,
    PROMPTS_SCHEMA,
    SchemaError,
    frame_to_scenes,
    read_table,
    scenes_to_frame,
    write_table,
)
from lvdiffusor.detect import OverlayPanel, make_detector, overlay_grid, score_scenes
from lvdiffusor.detect.metrics import match_scenes, per_category, yaw_errors, yaw_summary
from lvdiffusor.detect.base import Detector, DetectorError, detect_all
from lvdiffusor.domains import Domain
from lvdiffusor.io import file_kind, write_bytes, write_json
from lvdiffusor.jobs.pipeline import StageContext, stage_main
from lvdiffusor.jobs.sharding import Shard, finish, merge_metrics, merge_tables, shard_folders
from lvdiffusor.jobs.tracking import stage_run
from lvdiffusor.paths import Paths
from lvdiffusor.scene import Scene, SceneObject


def load_image(path: str | Path) -> Image.Image:
    """Returns the image at `path` fully decoded as RGB; DetectorError names a bad file.

    An image of more pixels than PIL's decompression-bomb bound (Image.MAX_IMAGE_PIXELS, 89 M)
    is refused before it is decoded, like a corrupt one: a small file can claim gigapixels.
    Only a regular file is an image: a FIFO (whose open would wait for a writer forever), a
    device, a socket or a folder named X.png is refused unopened, as "not a regular file (a FIFO)".
    """
    try:
        _check_regular(path, os.stat(path).st_mode)
        # O_NONBLOCK: should a FIFO take the file's place after the check, opening it does not wait.
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
        with open(fd, "rb") as fh:
            _check_regular(path, os.fstat(fh.fileno()).st_mode)
            with warnings.catch_warnings():
                warnings.simplefilter("error", Image.DecompressionBombWarning)
                with Image.open(fh) as im:
                    im.load()  # decode now: a truncated PNG fails here, not later
                    return im.convert("RGB")
    except DetectorError:
        raise
    except UnidentifiedImageError:  # what PIL says of a path, not of the file object read here
        raise DetectorError(f"{path}: unreadable image: cannot identify image file {str(path)!r}") from None
    except (OSError, SyntaxError, ValueError, Image.DecompressionBombError, Image.DecompressionBombWarning) as err:
        raise DetectorError(f"{path}: unreadable image: {err}") from None


def _check_regular(path: str | Path, mode: int) -> None:
    """Raises DetectorError unless `mode` is a regular file's, saying what the file is instead."""
    if not stat.S_ISREG(mode):
        raise DetectorError(f"{path}: unreadable image: not a regular file ({file_kind(mode)})")


@dataclass
class DetectionRun:
    """What one pass over the files produced."""

    detections: dict[str, list[SceneObject]] = field(default_factory=dict)  # file stem -> objects
    unreadable: list[str] = field(default_factory=list)  # file names
    empty: list[str] = field(default_factory=list)  # stems of readable images with no objects
    seconds: float = 0.0

    @property
    def images(self) -> int:
        return len(self.detections)

    @property
    def images_per_s(self) -> float:
        return self.images / self.seconds if self.seconds > 0 else 0.0


def detect_files(files: Sequence[Path], detector: Detector, desc: str = "detect") -> DetectionRun:
    """Returns the detections of each readable file, keyed by file stem, in file order.

    Images go to the detector `detector.batch_size` at a time (1 when it has none), so a
    model backend can batch them on its device. A detector whose class says `parallel = True`
    (a pure function of the image, e.g. the pixel detector) reads chunks of the files in worker
    processes (lvdiffusor.workers), with the same result.
    """
    from lvdiffusor.workers import map_tasks, resolve_workers

    start = time.perf_counter()
    files = list(files)
    workers = resolve_workers(0, len(files) // MIN_PER_WORKER) if getattr(type(detector), "parallel", False) else 1
    if workers > 1:
        chunks = [files[k:k + _CHUNK] for k in range(0, len(files), _CHUNK)]
        parts = map_tasks(_detect_chunk, [(detector, c, desc) for c in chunks], workers, desc=desc)
        run = DetectionRun()
        for part in parts:
            run.detections.update(part.detections)
            run.unreadable.extend(part.unreadable)
            run.empty.extend(part.empty)
    else:
        run = _detect_serial(files, detector, desc)
    run.seconds = time.perf_counter() - start
    return run


_CHUNK = 16  # files per task of a worker process
MIN_PER_WORKER = 32  # files per worker process below which starting one costs more than it saves


def _detect_chunk(task: tuple[Detector, list[Path], str]) -> DetectionRun:
    detector, files, desc = task
    return _detect_serial(files, detector, desc, bar=False)


def _detect_serial(files: Sequence[Path], detector: Detector, desc: str, bar: bool = True) -> DetectionRun:
    run = DetectionRun()
    batch = max(int(getattr(detector, "batch_size", 1) or 1), 1)
    pending: list[tuple[str, Image.Image]] = []

    def flush() -> None:
        for (name, _), found in zip(pending, detect_all(detector, [im for _, im in pending])):
            run.detections[Path(name).stem] = found
            if not found:
                tqdm.write(f"{desc}: no objects detected in {name}", file=sys.stderr)
                run.empty.append(Path(name).stem)
        pending.clear()

    for path in tqdm(files, desc=desc, unit="img", disable=None if bar else True):
        try:
            pending.append((Path(path).name, load_image(path)))
        except DetectorError as err:
            tqdm.write(f"{desc}: skipped {err}", file=sys.stderr)
            run.unreadable.append(Path(path).name)
        if len(pending) >= batch:
            flush()
    flush()
    return run


OVERLAY_SCENES = 4


def _inputs(domain: Domain, paths: Paths):
    """Returns the prompts (by scene id), the VLM's truth and the image files, checked."""
    prompts = read_table(paths.prompts, PROMPTS_SCHEMA).set_index("scene_id")
    truth = {s.id: s.objects for s in frame_to_scenes(read_table(paths.vlm_truth, LAYOUT_SCHEMA))}
    files = sorted(paths.images.glob("*.png"))
    unknown = [f.name for f in files if f.stem not in prompts.index]
    if unknown:
        raise SchemaError(f"{paths.images / unknown[0]}: no scene {unknown[0][:-4]!r} in {paths.prompts}")
    return prompts, truth, files


def detect(params, domain: Domain, paths: Paths, shard: Shard | None = None) -> dict:
    """Returns the stage's metrics after writing detections, metrics and the overlay figure.

    With a shard, only its images are detected, into the shard's folder (merged later).
    """
    prompts, truth, files = _inputs(domain, paths)
    detector = make_detector(to_dict(params.detector), domain)
    run = detect_files(shard.select(files) if shard else files, detector, desc=f"detect {domain.name}")
    frame = _frame(params, domain, paths, prompts, run, detector.name)
    if shard:
        out = shard.folder(paths.data, "detect")
        write_table(frame, out / "detections.parquet", DETECTIONS_SCHEMA)
        part = {"stems": list(run.detections), "unreadable": run.unreadable, "empty": run.empty,
                "seconds": run.seconds, "detector": detector.name}
        finish(out, part)
        return {"images": run.images, "unreadable_images": len(run.unreadable), "images_per_s": run.images_per_s}
    write_table(frame, paths.detections, DETECTIONS_SCHEMA)
    return _report(domain, paths, frame, truth, run, _yaw_known(params))


def merge(params, domain: Domain, paths: Paths, count: int) -> dict:
    """Returns the metrics after joining `count` detect shards into the stage's outputs."""
    _, truth, files = _inputs(domain, paths)
    parts = shard_folders(paths.data, "detect", count)
    order = {f.stem: k for k, f in enumerate(files)}  # the unsharded run's order: file order
    frame = merge_tables([p / "detections.parquet" for p in parts], DETECTIONS_SCHEMA, list(order), paths.detections)
    info = merge_metrics([json.loads((p / "shard.json").read_text()) for p in parts])
    found = {s.id: s.objects for s in frame_to_scenes(frame)}
    stems = sorted(info["stems"], key=order.__getitem__)
    run = DetectionRun({stem: found.get(stem, []) for stem in stems}, sorted(info["unreadable"]),
                       sorted(info["empty"], key=order.__getitem__), info["seconds"])
    return _report(domain, paths, frame, truth, run, _yaw_known(params))


def _frame(params, domain: Domain, paths: Paths, prompts, run: DetectionRun, detector: str):
    """Returns the detections table of a run, with each scene's provenance."""
    scenes = []
    for stem, objects in run.detections.items():
        row = prompts.loc[stem]
        meta = {"prompt": row["prompt"], "seed": int(row["seed"]), "vlm": str(params.vlm.name),
                "image_path": str((paths.images / f"{stem}.png").relative_to(paths.root)),
                "detector": detector}
        scenes.append(Scene(stem, objects, meta))
    return scenes_to_frame(scenes, domain.name, prompts["split"].to_dict(), list(DETECTIONS_SCHEMA)[len(LAYOUT_SCHEMA):])


def _yaw_known(params) -> bool:
    """Returns whether params.yaml's detector measures yaw (its class's `yaw_known`), without building it."""
    from hydra.utils import get_class

    return bool(getattr(get_class(str(params.detector["_target_"])), "yaw_known", False))


def _report(domain: Domain, paths: Paths, frame, truth: dict, run: DetectionRun, yaw_known: bool) -> dict:
    """Returns the metrics of a run scored against the VLM's truth, after writing detect.json and the overlay."""
    ids = list(run.detections)
    truths = [truth.get(i, []) for i in ids]
    found = list(run.detections.values())
    matches = match_scenes(truths, found)
    counts = score_scenes(truths, found, matches=matches)
    yaw = {}
    if yaw_known:
        errors = yaw_errors(truths, found, {c: domain.symmetry(c) for c in domain.categories}, matches=matches)
        yaw = yaw_summary({c: errors[c] for c in domain.categories if c in errors})
    metrics = {
        **counts.summary(),
        # Per category: the median yaw error (degrees, modulo its symmetry) of the matched
        # objects of the right category, and the share within 5 degrees, against what was drawn.
        "yaw_known": yaw_known,
        "yaw": yaw,
        "per_category": per_category(truths, found, domain.categories, matches=matches),
        "images": run.images,
        "unreadable_images": len(run.unreadable),
        "scenes_without_detections": len(run.empty),
        "objects_detected": int(len(frame)),
        "images_per_s": run.images_per_s,
    }
    write_json(paths.domain_reports.detect, metrics)
    panels = [OverlayPanel(load_image(paths.images / f"{i}.png"), run.detections[i], truth.get(i), i)
              for i in ids[:OVERLAY_SCENES]]
    buf = io.BytesIO()
    overlay_grid(panels, domain).save(buf, format="PNG")
    write_bytes(paths.domain_reports.detections_overlay, buf.getvalue())
    return metrics


def summary_line(domain: Domain, m: dict) -> str:
    """Returns the one line printed at the end of the stage."""
    return (
        f"detect {domain.name}: {m['images']} images ({m['unreadable_images']} unreadable, "
        f"{m['scenes_without_detections']} with no detections), {m['objects_detected']} objects; "
        f"precision {m['precision']:.3f}, recall {m['recall']:.3f}, category accuracy "
        f"{m['category_accuracy']:.3f}; non-overlapping: recall {m['recall_isolated']:.3f}, "
        f"accuracy {m['category_accuracy_isolated']:.3f}; {m['images_per_s']:.1f} images/s"
    )


def add_arguments(p) -> None:
    p.add_argument("--shard", default=None, help="detect only shard i/n of the images (also the param `shard`)")
    p.add_argument("--merge", type=int, default=None, metavar="N", help="merge N finished shards into the outputs")


def main() -> None:
    def body(ctx: StageContext) -> None:
        assert ctx.domain is not None and ctx.paths is not None
        if ctx.args.merge:
            print(summary_line(ctx.domain, merge(ctx.params, ctx.domain, ctx.paths, ctx.args.merge)))
            return
        shard = Shard.parse(ctx.args.shard or ctx.params.get("shard"))
        with stage_run("detect", ctx.domain.name, ctx.params, extra={"shard": str(shard)}) as run:
            metrics = detect(ctx.params, ctx.domain, ctx.paths, shard)
            run.log_metrics(metrics)
            if not shard:
                run.log_artifact(ctx.paths.domain_reports.detect)
                run.log_artifact(ctx.paths.domain_reports.detections_overlay)
        if shard:
            print(f"detect {ctx.domain.name}: shard {shard.index}/{shard.count}: {metrics['images']} images")
        else:
            print(summary_line(ctx.domain, metrics))

    stage_main("detect", body, add_arguments=add_arguments)


if __name__ == "__main__":
    main()
