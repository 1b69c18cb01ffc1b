"""Stage `prompts`: the VLM prompts of one domain, one per scene of every split.

Samples each scene's objects from the domain (required, optional, companions, at most
max_objects) and writes the paper's prompt template with the scene's seed. Draws
ceil(size * oversample) prompts per split, so rejected scenes still leave the sizes.
Writes data/D/prompts.parquet (PROMPTS_SCHEMA).
"""

from __future__ import annotations

import json

import pandas as pd

from lvdiffusor.data import PROMPTS_SCHEMA, SPLITS, write_table
from lvdiffusor.domains import Domain
from lvdiffusor.jobs.pipeline import StageContext, stage_main
from lvdiffusor.jobs.tracking import stage_run
from lvdiffusor.paths import Paths
from lvdiffusor.prompting import make_prompts


def prompts(seed: int, domain: Domain, paths: Paths) -> dict:
    """Returns the stage's metrics after writing the domain's prompts table."""
    table = make_prompts(domain, seed)
    write_table(table, paths.prompts, PROMPTS_SCHEMA)
    return prompt_metrics(table)


def prompt_metrics(table: pd.DataFrame) -> dict:
    """Returns the counts per split, the mean objects per prompt and how often each is asked for."""
    requested = [json.loads(r) for r in table["requested"]]
    per_category: dict[str, int] = {}
    for counts in requested:
        for c, n in counts.items():
            per_category[c] = per_category.get(c, 0) + n
    return {
        "prompts": int(len(table)),
        **{f"prompts_{s}": int((table["split"] == s).sum()) for s in SPLITS},
        "mean_objects_per_prompt": float(sum(sum(c.values()) for c in requested) / max(len(table), 1)),
        "max_objects_per_prompt": int(max((sum(c.values()) for c in requested), default=0)),
        "requested": dict(sorted(per_category.items())),
    }


def main() -> None:
    def body(ctx: StageContext) -> None:
        assert ctx.domain is not None and ctx.paths is not None
        with stage_run("prompts", ctx.domain.name, ctx.params) as run:
            metrics = prompts(int(ctx.params.seed), ctx.domain, ctx.paths)
            run.log_metrics(metrics)
        splits = ", ".join(f"{metrics[f'prompts_{s}']} {s}" for s in SPLITS)
        print(
            f"prompts {ctx.domain.name}: {metrics['prompts']} prompts ({splits}), "
            f"{metrics['mean_objects_per_prompt']:.2f} objects per prompt -> {ctx.paths.prompts}"
        )

    stage_main("prompts", body)


if __name__ == "__main__":
    main()
