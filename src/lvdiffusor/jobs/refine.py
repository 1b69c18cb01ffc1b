"""Stage `refine`: the LLM's two-phase chain of thought over every detected scene of a domain
(one fresh exchange per scene), with the backend the Hydra group `llm` names.

Reads data/D/detections.parquet. Writes data/D/refined.parquet, data/D/rejections.parquet (one
row per rejected scene, with its reason), data/D/transcripts.jsonl (every request and answer),
the answer cache llm_cache/D/refine/ and reports/domains/D/refine.json.
"""

from __future__ import annotations

from lvdiffusor.config import to_dict
from lvdiffusor.data import check_finite, frame_to_scenes, read_table
from lvdiffusor.domains import Domain
from lvdiffusor.jobs.pipeline import StageContext, stage_main
from lvdiffusor.jobs.tracking import stage_run
from lvdiffusor.llm import load_llm_config, make_llm
from lvdiffusor.llm.batch import (
    DETECTION_META,
    DETECTIONS_SCHEMA,
    REFINED_SCHEMA,
    check_sizes,
    refine_scenes,
    summary_line,
    write_outputs,
)
from lvdiffusor.paths import Paths


def refine(llm_cfg: dict, domain: Domain, paths: Paths) -> dict:
    """Returns the stage's metrics after writing the refined layouts, rejections and transcripts."""
    detections = read_table(paths.detections, DETECTIONS_SCHEMA)
    check_finite(detections, paths.detections)
    check_sizes(detections, paths.detections)
    scenes = frame_to_scenes(detections, DETECTION_META)
    cfg = load_llm_config(llm_cfg)
    refiner = make_llm(llm_cfg, domain, cache_root=paths.llm_cache, examples_dir=paths.root / cfg.examples)
    batch = refine_scenes(refiner, scenes, desc=f"refine {domain.name}")
    return write_outputs(batch, refiner, REFINED_SCHEMA, paths.refined, paths.transcripts,
                         paths.domain_reports.refine, rejections=paths.rejections)


def main() -> None:
    def body(ctx: StageContext) -> None:
        assert ctx.domain is not None and ctx.paths is not None
        llm_cfg = to_dict(ctx.params.llm)
        with stage_run("refine", ctx.domain.name, ctx.params) as run:
            metrics = refine(llm_cfg, ctx.domain, ctx.paths)
            run.log_metrics({k: v for k, v in metrics.items() if v is not None})
            run.log_artifact(ctx.paths.domain_reports.refine)
        print(summary_line("refine", ctx.domain.name, metrics))

    stage_main("refine", body)


if __name__ == "__main__":
    main()
