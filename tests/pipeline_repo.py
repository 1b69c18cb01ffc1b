"""A temporary copy of the project as its own git + DVC repository, for pipeline tests."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def env_for(repo: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.update(
        PATH=f"{BIN}{os.pathsep}{env.get('PATH', '')}",
        LVD_TRACKING="1",
        MLFLOW_DISABLE_TELEMETRY="true",
        DVC_NO_ANALYTICS="1",
        GIT_AUTHOR_NAME="lvd-test",
        GIT_AUTHOR_EMAIL="lvd-test@localhost",
        GIT_COMMITTER_NAME="lvd-test",
        GIT_COMMITTER_EMAIL="lvd-test@localhost",
    )
    env.pop("MLFLOW_TRACKING_URI", None)
    env.pop("DVC_EXP_NAME", None)
    env.pop("LVD_ROOT", None)
    return env


RECORDER = Path(__file__).resolve().parent / "read_recorder"


def reads_dir(repo: Path) -> Path:
    """The folder beside `repo` where its recorded repro wrote the params keys each process read."""
    return repo.with_name(repo.name + "-reads")


def recording_env(folder: Path) -> dict[str, str]:
    """The environment additions that make every Python process record its params reads into `folder`."""
    folder.mkdir(parents=True, exist_ok=True)
    path = os.environ.get("PYTHONPATH")
    return {"LVD_RECORD_READS": str(folder), "PYTHONPATH": str(RECORDER) + (os.pathsep + path if path else "")}


def recorded_reads(folder: Path) -> dict[tuple[str, ...], set[str]]:
    """Returns {argv of a process that read params: the keys it and its descendants read}."""
    import json

    procs: dict[int, dict] = {}
    for f in folder.glob("*.jsonl"):
        lines = [json.loads(line) for line in f.read_text(encoding="utf-8").splitlines() if line]
        for line in lines:
            if isinstance(line, dict):
                head = procs.setdefault(line["pid"], {"keys": set()})
                head.update(ppid=line["ppid"], argv=tuple(line["argv"]))
            else:
                head["keys"].add(line)

    def root(pid: int) -> int:
        while procs[pid]["ppid"] in procs:
            pid = procs[pid]["ppid"]
        return pid

    out: dict[tuple[str, ...], set[str]] = {}
    for pid, proc in procs.items():
        out.setdefault(procs[root(pid)]["argv"], set()).update(proc["keys"])
    return out


def stage_names(repo: Path, domains) -> set[str]:
    """Returns the stage names that `repo`'s dvc.yaml defines: a foreach stage (over
    `${domain_names}`, the only loop dvc.yaml uses) once per domain, as stage@domain."""
    import yaml

    names = set()
    for name, body in yaml.safe_load((repo / "dvc.yaml").read_text())["stages"].items():
        if "foreach" in body:
            assert body["foreach"] == "${domain_names}", name
            names |= {f"{name}@{d}" for d in domains}
        else:
            names.add(name)
    return names


def run(cmd: list[str] | str, repo: Path, timeout: float = 900, check: bool = True,
        env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """Runs a command in `repo` (with `env` added to the environment); on failure raises with its output."""
    proc = subprocess.run(
        cmd, cwd=repo, env={**env_for(repo), **(env or {})}, capture_output=True, text=True, timeout=timeout,
        shell=isinstance(cmd, str)
    )
    if check and proc.returncode != 0:
        raise AssertionError(f"{cmd} failed ({proc.returncode}):\n{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}")
    return proc


def make_repo(dest: Path, overrides: tuple[str, ...] = ("profile=smoke",),
              before_params: Callable[[Path], None] | None = None) -> Path:
    """Copies the project's tracked and unignored files into `dest`, calls `before_params(dest)`
    (e.g. to add a domain's file), composes params with `overrides`, and commits it all as a
    fresh git repository."""
    files = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    for rel in files:
        src = ROOT / rel
        # Not the project's dvc.lock: it records the default profile's runs, which a smoke copy
        # reruns anyway, and DVC parses and rewrites the whole lock after every stage (on 350 kB
        # that was most of a small stage's time).
        if not src.is_file() or rel == "dvc.lock":
            continue
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, target)
    # Make the profile the default of conf/ too: `dvc exp run` composes conf/ (hydra.enabled),
    # and a queued experiment must stay as small as params.yaml says.
    for o in overrides:
        if o.startswith("profile="):
            config = dest / "conf" / "config.yaml"
            text = config.read_text()
            assert "  - profile: default\n" in text
            config.write_text(text.replace("  - profile: default\n", f"  - profile: {o.split('=', 1)[1]}\n"))
    if before_params is not None:
        before_params(dest)
    run(["git", "init", "-q"], dest)
    run([str(BIN / "lvd"), "params", "--write", *overrides], dest)
    run(["git", "add", "-A"], dest)
    run(["git", "commit", "-qm", "smoke copy"], dest)
    return dest
