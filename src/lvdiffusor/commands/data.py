"""`lvd data diff A B`: what changed between two dataset versions (paths or git revisions);
`lvd data stats`: the per-variant dataset statistics of every domain as a Markdown table."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from lvdiffusor.config import repo_root
from lvdiffusor.io import file_kind
from lvdiffusor.dataset_variants import VARIANTS, check_statistics, statistics_table
from lvdiffusor.dataset_versions import diff_versions, format_diff, load_version, to_json
from lvdiffusor.errors import LvdError
from lvdiffusor.paths import Paths

NAME = "data"
HELP = "dataset tools: diff two versions, print the statistics table"


class StatsError(LvdError, ValueError):
    """The dataset statistics are missing or unreadable."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="data_command", metavar="ACTION", required=True)
    diff = sub.add_parser("diff", help="compare two dataset versions",
                          description="A and B are each a dataset folder (data/D/dataset), a variant "
                          "parquet file, or a git revision (tag, branch, commit) read through dvc.api.")
    diff.add_argument("a", metavar="A")
    diff.add_argument("b", metavar="B")
    diff.add_argument("--domain", default=None, help="only this domain")
    diff.add_argument("--variant", choices=VARIANTS, default=None, help="only this variant")
    diff.add_argument("--json", action="store_true", help="print JSON instead of a table")
    diff.set_defaults(_data_run=_diff)
    stats = sub.add_parser("stats", help="per-variant statistics of reports/domains/D/dataset.json as Markdown")
    stats.add_argument("--domain", nargs="+", default=None, help="these domains only (default: params domain_names)")
    stats.set_defaults(_data_run=_stats)


def _diff(args: argparse.Namespace) -> int:
    repo = repo_root()
    a = load_version(args.a, repo, args.domain, args.variant)
    b = load_version(args.b, repo, args.domain, args.variant)
    diff = diff_versions(a, b, _symmetries(repo))
    print(to_json(diff) if args.json else format_diff(diff))
    return 0


def _symmetries(root: Path) -> dict[str, str]:
    """Returns {category: symmetry} of every domain's vocabulary in params.yaml ({} without one)."""
    from lvdiffusor.config import load_params

    path = root / "params.yaml"
    if not path.exists():
        return {}
    params = load_params(path)
    return {c: spec["symmetry"] for d in params.domain_names for c, spec in params.domains[d].vocabulary.items()}


def _stats(args: argparse.Namespace) -> int:
    root = repo_root()
    found = {}
    from lvdiffusor.config import load_params

    for name in args.domain or list(load_params(root / "params.yaml").domain_names):
        path = Paths(root, name).domain_reports.dataset
        if path.exists():
            found[name] = check_statistics(_read_json(path), path)
    if not found:
        raise StatsError(f"no reports/domains/<domain>/dataset.json under {root}: run the dataset stage (dvc repro)")
    print(statistics_table(found))
    return 0


def _read_json(path: Path) -> object:
    """Returns the JSON document at `path`; StatsError names the file when it is no JSON file."""
    if not path.is_file():  # a FIFO would block the read forever
        raise StatsError(f"{path}: not a regular file ({file_kind(path.stat().st_mode)})")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as err:
        raise StatsError(f"{path}: not valid JSON: not UTF-8 text ({err.reason} at byte {err.start})") from None
    except json.JSONDecodeError as err:
        raise StatsError(f"{path}: not valid JSON: {err}") from None
    except RecursionError:
        raise StatsError(f"{path}: not valid JSON: nested too deeply") from None
    except ValueError as err:  # e.g. an integer of more digits than int() takes
        raise StatsError(f"{path}: not valid JSON: {' '.join(str(err).split())}") from None


def run(args: argparse.Namespace) -> int:
    return int(args._data_run(args))
