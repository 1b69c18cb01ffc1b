"""Stage `imagine_text_only`: the paper's "w/o VLM" ablation. The same LLM backend lays out
each prompt's object list alone: no image, no detected positions.

The objects are the prompt's `requested` counts; their sizes are drawn inside the vocabulary
ranges by a generator seeded with the prompt's seed (lvdiffusor.llm.batch.text_only_objects).
Reads data/D/prompts.parquet. Writes data/D/text_only.parquet, data/D/transcripts_text_only.jsonl,
the answer cache llm_cache/D/text_only/ and reports/D/text_only.json.
"""

from __future__ import annotations

from lvdiffusor.config import to_dict
from lvdiffusor.data import PROMPTS_SCHEMA, read_table, write_table
from lvdiffusor.domains import Domain
from lvdiffusor.io import write_json, write_text
from lvdiffusor.llm import dump_transcript, make_llm
from lvdiffusor.llm.batch import TEXT_ONLY_SCHEMA, layout_prompts
from lvdiffusor.pipeline import Paths, StageContext, stage_main
from lvdiffusor.tracking import stage_run


def imagine_text_only(llm_cfg: dict, domain: Domain, paths: Paths) -> dict:
    """Returns the stage's metrics after writing the text-only layouts and their transcripts."""
    prompts = read_table(paths.prompts, PROMPTS_SCHEMA)
    refiner = make_llm(
        llm_cfg, domain, cache_root=paths.llm_cache, examples_dir=paths.root / llm_cfg.get("examples", "conf/llm/examples")
    )
    batch = layout_prompts(refiner, prompts, where=str(paths.prompts), desc=f"text-only {domain.name}")
    write_table(batch.frame(TEXT_ONLY_SCHEMA), paths.text_only, TEXT_ONLY_SCHEMA)
    write_text(paths.text_only_transcripts, dump_transcript(batch.transcript()))
    # The cache folder is a DVC output: it must exist even when no answer was stored.
    (paths.llm_cache / "text_only").mkdir(parents=True, exist_ok=True)
    metrics = batch.metrics(domain) | {"llm": refiner.backend.label, "model": refiner.backend.model}
    write_json(paths.reports / "text_only.json", metrics)
    return metrics


def summary_line(domain: Domain, m: dict) -> str:
    """Returns the one line printed at the end of the stage."""
    reasons = ", ".join(f"{n} {r}" for r, n in m["rejected_by_reason"].items()) or "none"
    func = "n/a" if m["functional_rate"] is None else f"{m['functional_rate']:.3f}"
    return (
        f"imagine_text_only {domain.name} ({m['llm']}): {m['scenes_in']} object lists, "
        f"{m['accepted']} laid out, {m['rejected']} rejected ({reasons}); {m['reasks']} re-asks; "
        f"cache {m['cache_hits']} hits, {m['cache_misses']} misses; functional {func}"
    )


def main() -> None:
    def body(ctx: StageContext) -> None:
        assert ctx.domain is not None and ctx.paths is not None
        name = ctx.domain.name
        llm_cfg = to_dict(ctx.params.llm)
        logged = {"llm": llm_cfg, "domain": to_dict(ctx.params.domains[name])}
        with stage_run("imagine_text_only", name, ctx.params, logged=logged) as run:
            metrics = imagine_text_only(llm_cfg, ctx.domain, ctx.paths)
            run.log_metrics({k: v for k, v in metrics.items() if v is not None})
            run.log_artifact(ctx.paths.reports / "text_only.json")
        print(summary_line(ctx.domain, metrics))

    stage_main("imagine_text_only", body)


if __name__ == "__main__":
    main()
