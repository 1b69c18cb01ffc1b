"""Stage `evaluate`: the paper's arrangement evaluation of one domain.

Ours (full model), Ours w/o LLM, Ours w/o VLM, DALL-E-Bot-style and Rand-No-Coll each give
eval.num_samples goals for every test configuration; the coverage score, marginal KL, functional
accuracy, collision and out-of-workspace rates and time per goal go to reports/D/metrics.json
(DVC metrics) and MLflow, the figures to reports/D/figures/ (swapped in whole).
"""

from __future__ import annotations

from pathlib import Path

from lvdiffusor.config import to_dict
from lvdiffusor.domains import Domain
from lvdiffusor.evaluation import KLConfig, evaluate_methods, make_methods
from lvdiffusor.evaluation.figures import write_evaluation_figures
from lvdiffusor.evaluation.methods import LABELS
from lvdiffusor.evaluation.testset import load_test_scenes
from lvdiffusor.io import atomic_dir, write_json
from lvdiffusor.pipeline import Paths, StageContext, stage_main
from lvdiffusor.tracking import stage_run

VARIANTS = ("full", "no_llm", "no_vlm")


def evaluate(params, domain: Domain, paths: Paths) -> dict:
    """Returns the metrics of every method after writing metrics.json and the figures."""
    ev = to_dict(params["eval"])
    test_scenes = load_test_scenes({v: paths.dataset(v) for v in VARIANTS})
    methods = make_methods(params, domain, paths.model)
    kl_cfg = KLConfig.from_params(ev["kl"])
    evaluation = evaluate_methods(test_scenes, methods, domain, int(ev["num_samples"]), int(params["seed"]), kl_cfg)
    metrics = dict(evaluation.metrics, sampler=to_dict(params["sampler"]))
    with atomic_dir(paths.reports / "figures") as tmp:
        write_evaluation_figures(evaluation, domain, kl_cfg, Path(tmp), int(ev["gallery_scenes"]))
    write_json(paths.reports / "metrics.json", metrics)
    return metrics


def summary_line(metrics: dict) -> str:
    """Returns the one-line summary: coverage mean of every method, and ours' functional accuracy."""
    methods = metrics["methods"]
    cov = ", ".join(f"{LABELS.get(k, k)} {m['coverage']['mean']:.4f}" for k, m in methods.items())
    ours = methods.get("ours", {})
    fa = f"; ours functional {ours['functional_accuracy']:.2f}" if ours else ""
    return (f"evaluate {metrics['domain']}: {metrics['num_test_scenes']} test scenes x {metrics['num_samples']} goals; "
            f"coverage (m^2) {cov}{fa}")


def _mlflow_metrics(metrics: dict) -> dict:
    """Returns the numbers worth plotting across runs (nested; Run.log_metrics flattens them)."""
    return {"test_set": metrics["test_set"], **metrics["methods"]}


def main() -> None:
    def body(ctx: StageContext) -> None:
        assert ctx.domain is not None and ctx.paths is not None
        logged = {k: to_dict(ctx.params[k]) for k in ("seed", "eval", "sampler", "vlm", "detector")}
        with stage_run("evaluate", ctx.domain.name, ctx.params, logged=logged) as run:
            metrics = evaluate(ctx.params, ctx.domain, ctx.paths)
            run.log_metrics(_mlflow_metrics(metrics))
            run.log_artifact(ctx.paths.reports / "metrics.json")
            run.log_artifacts(ctx.paths.reports / "figures", artifact_path="figures")
        print(summary_line(metrics))

    stage_main("evaluate", body)


if __name__ == "__main__":
    main()
