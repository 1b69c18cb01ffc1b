"""Stage `imagine`: the VLM draws one top-down image per prompt of a domain.

The backend is the Hydra group `vlm` (procedural by default, sdxl as an optional extra).
Reads data/D/prompts.parquet; writes data/D/images/<scene_id>.png (the folder is swapped in
whole), data/D/vlm_truth.parquet (what a procedural VLM drew, read only to score the
detector; empty for a real model) and reports/D/imagine.json.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from lvdiffusor.config import to_dict
from lvdiffusor.data import LAYOUT_SCHEMA, PROMPTS_SCHEMA, SchemaError, read_table, scenes_to_frame, write_table
from lvdiffusor.domains import Domain
from lvdiffusor.io import atomic_dir, write_json
from lvdiffusor.pipeline import Paths, StageContext, stage_main
from lvdiffusor.tracking import stage_run
from lvdiffusor.vlm import ImagineRun, contact_sheet, imagine_prompts, make_vlm

SAMPLE_IMAGES = 9  # shown in MLflow as one contact sheet


def imagine(vlm_cfg: dict, domain: Domain, paths: Paths) -> ImagineRun:
    """Returns the run after writing the images, the VLM's truth table and imagine.json."""
    prompts = read_table(paths.prompts, PROMPTS_SCHEMA)
    wrong = prompts[prompts["domain"] != domain.name]
    if len(wrong):
        raise SchemaError(f"{paths.prompts}: scene {wrong['scene_id'].iloc[0]} belongs to domain {wrong['domain'].iloc[0]!r}, not {domain.name!r}")
    if prompts["scene_id"].duplicated().any():
        raise SchemaError(f"{paths.prompts}: scene id {prompts['scene_id'][prompts['scene_id'].duplicated()].iloc[0]!r} appears twice")
    vlm = make_vlm(vlm_cfg, domain)
    batch = int(vlm_cfg.get("batch_size") or 16)
    with atomic_dir(paths.images) as folder:
        run = imagine_prompts(vlm, prompts, folder, batch_size=batch, desc=f"imagine {domain.name}")
    split = dict(zip(prompts["scene_id"], prompts["split"]))
    write_table(scenes_to_frame(run.truth, domain.name, split), paths.vlm_truth, LAYOUT_SCHEMA)
    write_json(paths.reports / "imagine.json", {"vlm": vlm.name, **run.metrics()})
    return run


def log_samples(run, paths: Paths) -> None:
    """Logs a contact sheet of the first images to MLflow (not a DVC output: a glance only)."""
    files = sorted(paths.images.glob("*.png"))[:SAMPLE_IMAGES]
    if not files:
        return
    with tempfile.TemporaryDirectory() as tmp:
        sheet = Path(tmp) / "imagine_samples.png"
        contact_sheet(files).save(sheet)
        run.log_artifact(sheet, artifact_path="figures")


def main() -> None:
    def body(ctx: StageContext) -> None:
        assert ctx.domain is not None and ctx.paths is not None
        cfg = to_dict(ctx.params.vlm)
        logged = {"vlm": cfg, "domain": ctx.params.domains[ctx.domain.name]}
        with stage_run("imagine", ctx.domain.name, ctx.params, logged=logged) as run:
            result = imagine(cfg, ctx.domain, ctx.paths)
            run.log_metrics(result.metrics())
            run.log_artifact(ctx.paths.reports / "imagine.json")
            log_samples(run, ctx.paths)
        mistakes = ", ".join(f"{k} {v}" for k, v in sorted(result.mistakes.items())) or "none"
        print(
            f"imagine {ctx.domain.name}: {result.images} images with vlm={cfg['name']} "
            f"({len(result.failures)} failed) in {result.seconds:.1f} s, {result.images_per_s:.1f} images/s; "
            f"injected mistakes: {mistakes} -> {ctx.paths.images}"
        )

    stage_main("imagine", body)


if __name__ == "__main__":
    main()
