"""Stage `dataset`: assembles the full, no_llm and no_vlm variants of a domain with their splits,
and writes their statistics as DVC metrics (reports/domains/D/dataset.json) and to MLflow.

Reads data/D/{prompts,detections,refined,text_only}.parquet; writes data/D/dataset/ (swapped in
whole, so a failed run leaves the previous dataset in place), and data/joint/D.parquet, the train
and val scenes of the `full` variant, the domain's share of the joint model's training set, with
data/joint/D.json, what the joint model needs of the domain (lvdiffusor.functions.FunctionDomain).
Stage `joint` depends on the folder data/joint/, which only this stage writes, so that it reruns
when a domain's data change and for nothing else.
"""

from __future__ import annotations

import sys
from pathlib import Path

from lvdiffusor.data import LAYOUT_SCHEMA, read_table, write_table
from lvdiffusor.dataset_variants import assemble, check_variants, dataset_statistics, read_sources, summary_line, write_dataset
from lvdiffusor.domains import Domain
from lvdiffusor.functions import FunctionDomain
from lvdiffusor.io import atomic_dir, write_json
from lvdiffusor.jobs.pipeline import StageContext, stage_main
from lvdiffusor.jobs.tracking import stage_run
from lvdiffusor.names import FULL
from lvdiffusor.paths import Paths


def dataset(domain: Domain, paths: Paths) -> tuple[dict, list[str]]:
    """Returns (statistics, warnings) after writing the variants and the metrics of `domain`."""
    sources = read_sources(
        {"prompts": paths.prompts, "detections": paths.detections,
         "refined": paths.refined, "text_only": paths.text_only},
        domain,
    )
    assembly = assemble(sources, domain)
    with atomic_dir(paths.dataset_dir) as tmp:
        write_dataset(assembly, Path(tmp))
    full = read_table(paths.dataset(FULL), LAYOUT_SCHEMA)
    write_table(full[full["split"].isin(["train", "val"])], paths.joint_share, LAYOUT_SCHEMA)
    write_json(paths.joint_domain, FunctionDomain.of(domain).model_dump(mode="json"))
    stats = dataset_statistics(assembly, domain)
    write_json(paths.domain_reports.dataset, stats)
    return stats, assembly.warnings


def _mlflow_metrics(stats: dict) -> dict:
    """Returns the figures worth plotting across runs (nested; Run.log_metrics flattens them)."""
    keep = ("scenes", "functional_accuracy", "handedness_rate", "no_overlap_rate", "out_of_workspace_rate",
            "diversity_m", "source_out_of_workspace_rate", "rules", "split_scenes", "objects_per_scene")
    out = {v: {k: s[k] for k in keep} for v, s in stats["variants"].items()}
    out["shortfall"] = stats["shortfall"]
    out["dropped"] = stats["dropped"]
    return out


def main() -> None:
    def body(ctx: StageContext) -> None:
        assert ctx.domain is not None and ctx.paths is not None
        name = ctx.domain.name
        check_variants(ctx.params["variants"])
        with stage_run("dataset", name, ctx.params) as run:
            stats, warnings = dataset(ctx.domain, ctx.paths)
            run.log_metrics(_mlflow_metrics(stats))
            run.log_artifact(ctx.paths.domain_reports.dataset)
        for line in warnings:
            print(line, file=sys.stderr)
        print(summary_line(stats, ctx.domain))

    stage_main("dataset", body)


if __name__ == "__main__":
    main()

