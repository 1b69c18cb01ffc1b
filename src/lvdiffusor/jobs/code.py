"""Stage `code`: what each stage script runs, one small record per script, for DVC to compare.

For every script stages/NAME.py but its own, writes data/code/NAME.json: the script and the files
of src/lvdiffusor it may import (lvdiffusor.closure), each with the sha256 of its bytes. Each
stage of dvc.yaml depends on its script's record, so an edit reruns exactly the stages whose code
it touches, as when dvc.yaml listed each stage's files itself, and a record whose files did not
change is rewritten byte for byte, which reruns nothing.

Why not the files themselves: DVC rewrites the whole dvc.lock after every stage it runs, and with
the 45 stages each listing 30-50 files the lock held 400 kB, whose parse and dump took about 4 s a
stage (a sixth of a fresh `dvc repro`'s overhead). This stage reads no params and logs no MLflow
run: it describes the code, it is not a step of the method.
"""

from __future__ import annotations

import argparse
import hashlib
from pathlib import Path

from lvdiffusor.closure import stage_files
from lvdiffusor.config import repo_root
from lvdiffusor.errors import LvdError
from lvdiffusor.io import atomic_dir, write_json
from lvdiffusor.paths import code_record, code_records

STAGE = "code"  # its name in dvc.yaml
SCRIPT = f"{STAGE}.py"  # this stage's own script, which gets no record


def code_record_of(root: Path, script: Path) -> dict:
    """Returns the record of stage script `script`: {"script": path, "files": {path: sha256}}."""
    root = Path(root).resolve()
    files = {}
    for rel in stage_files(script, root):
        try:
            files[rel] = hashlib.sha256((root / rel).read_bytes()).hexdigest()
        except OSError as err:
            raise LvdError(f"{root / rel}: cannot read it ({err.strerror or err})") from None
    return {"script": str(Path(script).resolve().relative_to(root)), "files": files}


def write_code_records(root: Path) -> list[Path]:
    """Writes data/code/ (swapped in whole) with the record of every stage script; returns the records."""
    root = Path(root).resolve()
    scripts = sorted(p for p in (root / "stages").glob("*.py") if p.name != SCRIPT)
    if not scripts:
        raise LvdError(f"{root / 'stages'}: no stage scripts")
    records = {p: code_record_of(root, p) for p in scripts}  # every file read before anything is written
    with atomic_dir(code_records(root)) as tmp:
        for script, record in records.items():
            write_json(Path(tmp) / code_record(root, script).name, record)
    return [code_record(root, p) for p in scripts]


def main() -> None:
    from lvdiffusor.jobs.pipeline import guarded

    argparse.ArgumentParser(prog="stages/code.py", description=__doc__.splitlines()[0]).parse_args()

    def run(_) -> None:
        root = repo_root()
        written = write_code_records(root)
        print(f"code: the records of {len(written)} stage scripts -> {code_records(root)}")

    guarded("code", run, None)
