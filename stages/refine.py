"""Stage `refine`: the LLM's two-phase chain of thought over every detected scene of a domain
(one fresh exchange per scene), with the backend the Hydra group `llm` names.

Reads data/D/detections.parquet. Writes data/D/refined.parquet, data/D/rejections.parquet (one
row per rejected scene, with its reason), data/D/transcripts.jsonl (every request and answer),
the answer cache llm_cache/D/refine/ and reports/D/refine.json.
"""

from __future__ import annotations

from lvdiffusor.config import to_dict
from lvdiffusor.data import check_finite, frame_to_scenes, read_table, write_table
from lvdiffusor.domains import Domain
from lvdiffusor.io import write_json, write_text
from lvdiffusor.llm import dump_transcript, make_llm
from lvdiffusor.llm.batch import (
    DETECTION_META, DETECTIONS_SCHEMA, REFINED_SCHEMA, REJECTIONS_SCHEMA, check_sizes, refine_scenes,
)
from lvdiffusor.pipeline import Paths, StageContext, stage_main
from lvdiffusor.tracking import stage_run


def refine(llm_cfg: dict, domain: Domain, paths: Paths) -> dict:
    """Returns the stage's metrics after writing the refined layouts, rejections and transcripts."""
    detections = read_table(paths.detections, DETECTIONS_SCHEMA)
    check_finite(detections, paths.detections)
    check_sizes(detections, paths.detections)
    scenes = frame_to_scenes(detections, DETECTION_META)
    refiner = make_llm(
        llm_cfg, domain, cache_root=paths.llm_cache, examples_dir=paths.root / llm_cfg.get("examples", "conf/llm/examples")
    )
    batch = refine_scenes(refiner, scenes, desc=f"refine {domain.name}")
    write_table(batch.frame(REFINED_SCHEMA), paths.refined, REFINED_SCHEMA)
    write_table(batch.rejections(), paths.rejections, REJECTIONS_SCHEMA)
    write_text(paths.transcripts, dump_transcript(batch.transcript()))
    # The cache folder is a DVC output: it must exist even when no answer was stored.
    (paths.llm_cache / "refine").mkdir(parents=True, exist_ok=True)
    metrics = batch.metrics(domain) | {"llm": refiner.backend.label, "model": refiner.backend.model}
    write_json(paths.reports / "refine.json", metrics)
    return metrics


def summary_line(domain: Domain, m: dict) -> str:
    """Returns the one line printed at the end of the stage."""
    reasons = ", ".join(f"{n} {r}" for r, n in m["rejected_by_reason"].items()) or "none"
    disp = "n/a" if m["mean_displacement_m"] is None else f"{m['mean_displacement_m']:.3f} m"
    func = "n/a" if m["functional_rate"] is None else f"{m['functional_rate']:.3f}"
    return (
        f"refine {domain.name} ({m['llm']}): {m['scenes_in']} scenes, {m['refined']} refined, "
        f"{m['rejected']} rejected ({reasons}); {m['reasks']} re-asks; cache {m['cache_hits']} hits, "
        f"{m['cache_misses']} misses; functional {func}; mean displacement {disp}"
    )


def main() -> None:
    def body(ctx: StageContext) -> None:
        assert ctx.domain is not None and ctx.paths is not None
        name = ctx.domain.name
        llm_cfg = to_dict(ctx.params.llm)
        logged = {"llm": llm_cfg, "domain": to_dict(ctx.params.domains[name])}
        with stage_run("refine", name, ctx.params, logged=logged) as run:
            metrics = refine(llm_cfg, ctx.domain, ctx.paths)
            run.log_metrics({k: v for k, v in metrics.items() if v is not None})
            run.log_artifact(ctx.paths.reports / "refine.json")
        print(summary_line(ctx.domain, metrics))

    stage_main("refine", body)


if __name__ == "__main__":
    main()
