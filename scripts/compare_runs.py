"""Compares the pipeline outputs of two checkouts, timings aside: `python scripts/compare_runs.py A B`.

Every file under data/, models/, reports/ and llm_cache/ of both is compared byte for byte; a JSON
file that differs is compared again without its timing fields (keys naming seconds, times, rates
per second or minute). Prints how many files are identical and lists the ones that differ or that
only one side has. For checking that a change of code is a move, not a change of results.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

TIMING = re.compile(r"(second|_s$|time|per_minute|per_second|elapsed|duration|throughput|started|wall|fps|speed)", re.I)
FOLDERS = ("data", "models", "reports", "llm_cache")


def without_timings(value):
    """Returns a JSON value without the entries whose key names a timing."""
    if isinstance(value, dict):
        return {k: without_timings(v) for k, v in value.items() if not TIMING.search(k)}
    if isinstance(value, list):
        return [without_timings(v) for v in value]
    return value


def _files(root: Path) -> set[Path]:
    return {q.relative_to(root) for sub in FOLDERS if (root / sub).exists() for q in (root / sub).rglob("*") if q.is_file()}


def compare(a: Path, b: Path) -> tuple[int, list[str]]:
    """Returns (the number of identical files, lines naming each file that differs or is one-sided)."""
    fa, fb = _files(a), _files(b)
    lines = [f"only in {a if f in fa else b}: {f}" for f in sorted(fa ^ fb)]
    same = 0
    for f in sorted(fa & fb):
        x, y = (a / f).read_bytes(), (b / f).read_bytes()
        if x == y:
            same += 1
            continue
        if f.suffix == ".json":
            try:
                if without_timings(json.loads(x)) == without_timings(json.loads(y)):
                    same += 1
                    continue
            except ValueError:
                pass
        lines.append(f"differs: {f}")
    return same, lines


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__.splitlines()[0], file=sys.stderr)
        return 2
    same, lines = compare(Path(argv[0]), Path(argv[1]))
    print(f"identical (JSON timings aside): {same}; differing or one-sided: {len(lines)}")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
