"""Stage `report`: reports/README.md and reports/coverage.png from the four domains' results.

Reads reports/D/{metrics,dataset,execution}.json for every domain (a missing execution.json or
dataset.json is said to be missing in the report), puts the coverage and marginal KL tables as
measured beside the paper's stated claims, and logs both files to MLflow.
"""

from __future__ import annotations

from lvdiffusor.config import repo_root, to_dict
from lvdiffusor.evaluation.report import write_report
from lvdiffusor.pipeline import Paths, StageContext, stage_main
from lvdiffusor.tracking import stage_run


def report(params) -> tuple:
    """Returns (README path, coverage figure path, claims) after writing both files."""
    domains = list(params["domain_names"])
    folders = {d: Paths(repo_root(), d).reports for d in domains}
    return write_report(folders, Paths(repo_root(), domains[0]).reports_root, to_dict(params))


def summary_line(claims) -> str:
    """Returns the one-line summary: how many of the paper's claims hold on our numbers."""
    holds = sum(c.holds is True for c in claims)
    fails = sum(c.holds is False for c in claims)
    return f"report: {holds} of {len(claims)} of the paper's claims hold, {fails} do not; wrote reports/README.md"


def main() -> None:
    def body(ctx: StageContext) -> None:
        logged = {k: to_dict(ctx.params[k]) for k in ("domain_names", "eval", "sampler")}
        with stage_run("report", None, ctx.params, logged=logged) as run:
            readme, figure, claims = report(ctx.params)
            run.log_metrics({"claims_hold": sum(c.holds is True for c in claims),
                             "claims_fail": sum(c.holds is False for c in claims)})
            run.log_artifact(readme)
            run.log_artifact(figure)
        print(summary_line(claims))

    stage_main("report", body, per_domain=False)


if __name__ == "__main__":
    main()
