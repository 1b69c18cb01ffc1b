"""Rewrites the code deps of every stage in dvc.yaml to the stage script's import closure.

tests/test_declarations.py checks that dvc.yaml lists exactly each stage's import closure of
src/lvdiffusor; after a module moves, `python scripts/sync_code_deps.py` writes that list.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from test_declarations import import_closure  # noqa: E402


def main() -> int:
    path = ROOT / "dvc.yaml"
    lines = path.read_text().splitlines(keepends=True)
    out: list[str] = []
    for line in lines:
        if re.match(r"\s+- src/lvdiffusor/", line):
            continue  # dropped; the closure is written after the stage's script
        out.append(line)
        m = re.match(r"(\s+)- (stages/\w+\.py)\s*$", line)
        if m:
            closure = sorted(str(f.relative_to(ROOT)) for f in import_closure(ROOT / m.group(2)))
            out += [f"{m.group(1)}- {f}\n" for f in closure]
    path.write_text("".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
