"""`lvd data diff A B`: what changed between two dataset versions (paths or git revisions)."""

from __future__ import annotations

import argparse

from lvdiffusor.config import repo_root
from lvdiffusor.datadiff import diff_versions, format_diff, load_version, to_json
from lvdiffusor.datasets import VARIANTS
from lvdiffusor.domains import DOMAIN_NAMES

NAME = "data"
HELP = "dataset tools: diff two versions"


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="data_command", metavar="ACTION", required=True)
    diff = sub.add_parser("diff", help="compare two dataset versions",
                          description="A and B are each a dataset folder (data/D/dataset), a variant "
                          "parquet file, or a git revision (tag, branch, commit) read through dvc.api.")
    diff.add_argument("a", metavar="A")
    diff.add_argument("b", metavar="B")
    diff.add_argument("--domain", choices=DOMAIN_NAMES, default=None, help="only this domain")
    diff.add_argument("--variant", choices=VARIANTS, default=None, help="only this variant")
    diff.add_argument("--json", action="store_true", help="print JSON instead of a table")


def run(args: argparse.Namespace) -> int:
    repo = repo_root()
    a = load_version(args.a, repo, args.domain, args.variant)
    b = load_version(args.b, repo, args.domain, args.variant)
    diff = diff_versions(a, b)
    print(to_json(diff) if args.json else format_diff(diff))
    return 0
