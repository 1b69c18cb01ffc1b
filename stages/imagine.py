"""Stage `imagine`: the VLM draws one top-down image per prompt of a domain.

The backend is the Hydra group `vlm` (procedural by default, sdxl as an optional extra).
Reads data/D/prompts.parquet; writes data/D/images/<scene_id>.png (the folder is swapped in
whole), data/D/vlm_truth.parquet (what a procedural VLM drew, read only to score the
detector; empty for a real model) and reports/domains/D/imagine.json.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from lvdiffusor.config import to_dict
from lvdiffusor.data import LAYOUT_SCHEMA, PROMPTS_SCHEMA, SchemaError, read_table, scenes_to_frame, write_table
from lvdiffusor.domains import Domain
from lvdiffusor.io import atomic_dir, write_json
from lvdiffusor.pipeline import Paths, StageContext, stage_main
from lvdiffusor.sharding import Shard, finish, merge_files, merge_metrics, merge_tables, shard_folders
from lvdiffusor.tracking import stage_run
from lvdiffusor.vlm import ImagineRun, contact_sheet, imagine_prompts, make_vlm

SAMPLE_IMAGES = 9  # shown in MLflow as one contact sheet


def read_prompts(domain: Domain, paths: Paths):
    """Returns the domain's prompt table after checking it belongs to the domain."""
    prompts = read_table(paths.prompts, PROMPTS_SCHEMA)
    wrong = prompts[prompts["domain"] != domain.name]
    if len(wrong):
        raise SchemaError(f"{paths.prompts}: scene {wrong['scene_id'].iloc[0]} belongs to domain {wrong['domain'].iloc[0]!r}, not {domain.name!r}")
    if prompts["scene_id"].duplicated().any():
        raise SchemaError(f"{paths.prompts}: scene id {prompts['scene_id'][prompts['scene_id'].duplicated()].iloc[0]!r} appears twice")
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
    with atomic_dir(out / "images" if out else paths.images) as folder:
        run = imagine_prompts(vlm, prompts, folder, batch_size=batch, desc=f"imagine {domain.name}")
        write_table(scenes_to_frame(run.truth, domain.name, split), out / "vlm_truth.parquet" if out else paths.vlm_truth, LAYOUT_SCHEMA)
    metrics = {"vlm": vlm.name, **run.metrics()}
    finish(out, metrics) if out else write_json(paths.reports / "imagine.json", metrics)
    return run


def merge(domain: Domain, paths: Paths, count: int) -> dict:
    """Returns the merged metrics after joining `count` shards into the stage's outputs."""
    parts = shard_folders(paths.data, "imagine", count)
    order = list(read_prompts(domain, paths)["scene_id"])
    with atomic_dir(paths.images) as folder:
        merge_files([p / "images" for p in parts], folder, "*.png")
    merge_tables([p / "vlm_truth.parquet" for p in parts], LAYOUT_SCHEMA, order, paths.vlm_truth)
    metrics = merge_metrics([json.loads((p / "shard.json").read_text()) for p in parts])
    metrics["images_per_s"] = round(metrics["images"] / metrics["seconds"], 2) if metrics["seconds"] else 0.0
    write_json(paths.reports / "imagine.json", {**metrics, "shards": count})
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
                run.log_artifact(ctx.paths.reports / "imagine.json")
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
