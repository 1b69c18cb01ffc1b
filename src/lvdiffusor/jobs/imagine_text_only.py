"""Stage `imagine_text_only`: the paper's "w/o VLM" ablation. The same LLM backend lays out
each prompt's object list alone: no image, no detected positions.

The objects are the prompt's `requested` counts; their sizes are drawn inside the vocabulary
ranges by a generator seeded with the prompt's seed (lvdiffusor.llm.batch.text_only_objects).
Reads data/D/prompts.parquet. Writes data/D/text_only.parquet, data/D/transcripts_text_only.jsonl,
the answer cache llm_cache/D/text_only/ and reports/domains/D/text_only.json.
"""

from __future__ import annotations

from lvdiffusor.config import to_dict
from lvdiffusor.data import PROMPTS_SCHEMA, read_table
from lvdiffusor.domains import Domain
from lvdiffusor.jobs.pipeline import StageContext, stage_main
from lvdiffusor.jobs.tracking import stage_run
from lvdiffusor.llm import load_llm_config, make_llm
from lvdiffusor.llm.batch import TEXT_ONLY_SCHEMA, layout_prompts, summary_line, write_outputs
from lvdiffusor.paths import Paths


def imagine_text_only(llm_cfg: dict, domain: Domain, paths: Paths) -> dict:
    """Returns the stage's metrics after writing the text-only layouts and their transcripts."""
    prompts = read_table(paths.prompts, PROMPTS_SCHEMA)
    cfg = load_llm_config(llm_cfg)
    refiner = make_llm(llm_cfg, domain, cache_root=paths.llm_cache, examples_dir=paths.root / cfg.examples)
    batch = layout_prompts(refiner, prompts, where=str(paths.prompts), desc=f"text-only {domain.name}")
    return write_outputs(batch, refiner, TEXT_ONLY_SCHEMA, paths.text_only, paths.text_only_transcripts,
                         paths.domain_reports.text_only)


def main() -> None:
    def body(ctx: StageContext) -> None:
        assert ctx.domain is not None and ctx.paths is not None
        llm_cfg = to_dict(ctx.params.llm)
        with stage_run("imagine_text_only", ctx.domain.name, ctx.params) as run:
            metrics = imagine_text_only(llm_cfg, ctx.domain, ctx.paths)
            run.log_metrics({k: v for k, v in metrics.items() if v is not None})
            run.log_artifact(ctx.paths.domain_reports.text_only)
        print(summary_line("imagine_text_only", ctx.domain.name, metrics))

    stage_main("imagine_text_only", body)


if __name__ == "__main__":
    main()
