"""Stage `detect`: finds the objects of each generated image of a domain with the detector the
Hydra group `detector` names, and measures it against what the procedural VLM drew.

Reads data/D/images/*.png and data/D/prompts.parquet (provenance: prompt, seed, split), and
data/D/vlm_truth.parquet only to score the detector. Writes data/D/detections.parquet,
reports/D/detect.json and reports/D/detections_overlay.png.
"""

from __future__ import annotations

import io

import pyarrow as pa

from lvdiffusor.config import to_dict
from lvdiffusor.data import LAYOUT_SCHEMA, PROMPTS_SCHEMA, SchemaError, layout_schema, read_table
from lvdiffusor.data import frame_to_scenes, scenes_to_frame, write_table
from lvdiffusor.detect import OverlayPanel, make_detector, overlay_grid, score_scenes
from lvdiffusor.detect.runner import detect_files, load_image
from lvdiffusor.domains import Domain
from lvdiffusor.io import write_bytes, write_json
from lvdiffusor.pipeline import Paths, StageContext, stage_main
from lvdiffusor.scene import Scene
from lvdiffusor.tracking import stage_run

DETECTIONS_SCHEMA = layout_schema(
    {"confidence": pa.float32(), "prompt": pa.string(), "seed": pa.int64(),
     "image_path": pa.string(), "vlm": pa.string(), "detector": pa.string()}
)
OVERLAY_SCENES = 4


def detect(params, domain: Domain, paths: Paths) -> dict:
    """Returns the stage's metrics after writing detections, metrics and the overlay figure."""
    prompts = read_table(paths.prompts, PROMPTS_SCHEMA).set_index("scene_id")
    truth = {s.id: s.objects for s in frame_to_scenes(read_table(paths.vlm_truth, LAYOUT_SCHEMA))}
    files = sorted(paths.images.glob("*.png"))
    unknown = [f.name for f in files if f.stem not in prompts.index]
    if unknown:
        raise SchemaError(f"{paths.images / unknown[0]}: no scene {unknown[0][:-4]!r} in {paths.prompts}")
    detector = make_detector(to_dict(params.detector), domain)
    run = detect_files(files, detector, desc=f"detect {domain.name}")

    scenes = []
    for stem, objects in run.detections.items():
        row = prompts.loc[stem]
        meta = {"prompt": row["prompt"], "seed": int(row["seed"]), "vlm": str(params.vlm.name),
                "image_path": str((paths.images / f"{stem}.png").relative_to(paths.root)),
                "detector": detector.name}
        scenes.append(Scene(stem, objects, meta))
    frame = scenes_to_frame(scenes, domain.name, prompts["split"].to_dict(), list(DETECTIONS_SCHEMA)[len(LAYOUT_SCHEMA):])
    write_table(frame, paths.detections, DETECTIONS_SCHEMA)

    counts = score_scenes([truth.get(s.id, []) for s in scenes], [s.objects for s in scenes])
    metrics = {
        **counts.summary(),
        "images": run.images,
        "unreadable_images": len(run.unreadable),
        "scenes_without_detections": len(run.empty),
        "objects_detected": int(len(frame)),
        "images_per_s": run.images_per_s,
    }
    write_json(paths.reports / "detect.json", metrics)
    panels = [OverlayPanel(load_image(paths.images / f"{s.id}.png"), s.objects, truth.get(s.id), s.id)
              for s in scenes[:OVERLAY_SCENES]]
    buf = io.BytesIO()
    overlay_grid(panels, domain).save(buf, format="PNG")
    write_bytes(paths.reports / "detections_overlay.png", buf.getvalue())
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


def main() -> None:
    def body(ctx: StageContext) -> None:
        assert ctx.domain is not None and ctx.paths is not None
        logged = {"detector": to_dict(ctx.params.detector), "vlm": {"name": ctx.params.vlm.name}}
        with stage_run("detect", ctx.domain.name, ctx.params, logged=logged) as run:
            metrics = detect(ctx.params, ctx.domain, ctx.paths)
            run.log_metrics(metrics)
            run.log_artifact(ctx.paths.reports / "detect.json")
            run.log_artifact(ctx.paths.reports / "detections_overlay.png")
        print(summary_line(ctx.domain, metrics))

    stage_main("detect", body)


if __name__ == "__main__":
    main()
