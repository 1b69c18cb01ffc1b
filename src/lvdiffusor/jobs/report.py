"""Stage `report`: reports/README.md, its figures, the headline metrics and the README's result
blocks, from every domain's results.

Reads reports/domains/D/{metrics,dataset,detect,execution}.json and reports/domains/D/train/ of
every domain in params `domain_names` and reports/studies/ (a missing file is said to be missing in
the report). Writes reports/README.md, reports/coverage.png and the studies' figures,
reports/headline.json (the DVC metrics) and rewrites the marked result blocks of README.md, so
that no figure there is typed by hand.
"""

from __future__ import annotations

from lvdiffusor.config import repo_root, stage_params
from lvdiffusor.jobs.pipeline import StageContext, stage_main
from lvdiffusor.jobs.tracking import stage_run
from lvdiffusor.paths import Paths
from lvdiffusor.reporting.report import write_report


def report(params) -> list:
    """Returns the claims after writing the report, the headline metrics and the README's blocks.

    The report sees exactly the params that dvc.yaml declares for it (all of them outside a
    checkout); everything else it shows comes from the domains' result files."""
    root = repo_root()
    domains = list(params["domain_names"])
    folders = {d: Paths(root, d).reports for d in domains}
    return write_report(folders, Paths(root, domains[0]).reports_root, stage_params(params, "report"),
                        readme=Paths(root, domains[0]).readme)


def summary_line(claims) -> str:
    """Returns the one-line summary: how many claim checks hold."""
    holds = sum(c.holds is True for c in claims)
    fails = sum(c.holds is False for c in claims)
    return f"report: {holds} of {len(claims)} claim checks hold, {fails} do not; wrote reports/README.md and README.md's results"


def main() -> None:
    def body(ctx: StageContext) -> None:
        with stage_run("report", None, ctx.params) as run:
            claims = report(ctx.params)
            run.log_metrics({"claims_hold": sum(c.holds is True for c in claims),
                             "claims_fail": sum(c.holds is False for c in claims)})
            run.log_artifact(Paths(repo_root(), ctx.params["domain_names"][0]).report.readme)
        print(summary_line(claims))

    stage_main("report", body, per_domain=False)


if __name__ == "__main__":
    main()
