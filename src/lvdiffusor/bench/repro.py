"""`lvd bench repro`: the README's quick start on a fresh clone, timed: set-up, every stage, the whole.

Clones the repository's HEAD into a new directory (`--workdir`, default a temporary one, removed
afterwards unless `--keep`; kept, and named, when the quick start fails), runs `bash
scripts/quickstart.sh --force` there (a fresh ./.venv, then `dvc repro --force` on the embedded
defaults, with no DVC cache to restore from), and prints
the seconds of the set-up, of each stage summed over its domains, and of the whole, measured by
the clock of this process as the lines of `dvc repro` arrive. `--force` runs every stage: without
it, a stage whose outputs are committed to git and whose inputs come out byte-identical (stage
execute: its inputs are the models) is skipped as up to date, which a change to the models would
not allow; `--no-force` times the quick start as it is. The issue's target is the whole `dvc repro` in
30 minutes on a 2-core machine; run it on a quiet one, since the figure is a wall-clock time.
The machines differ from day to day, so the bench runs `lvd bench probe` (a fixed piece of the
pipeline's kind of work, written against the libraries alone) before and after the quick start
and prints both: two runs' minutes compare through their probes (`--no-probe` leaves it out).

    lvd bench repro                  # 24-36 minutes on 2 cores, by the day (the target is 30)
    lvd bench repro --no-probe       # without the machine's probe (20 s before and after)
    lvd bench repro --keep --workdir /tmp/lvd-fresh
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterable, Sequence
from pathlib import Path

from lvdiffusor.errors import LvdError
from lvdiffusor.procgroup import stop_group

# A stage's time runs from the line dvc prints as it takes it up (to run it, or to find it up to
# date or cached) to the next such line.
_STAGE = re.compile(r"(?:Running stage|^Stage) '([^']+)'")
_SETUP_DONE = "setup done:"


def stage_seconds(lines: Iterable[tuple[float, str]], end: float) -> tuple[float | None, dict[str, float]]:
    """Returns (the second the set-up ended at, or None; {stage: seconds}) from timestamped output
    lines of quickstart.sh: a stage runs from its "Running stage 'name@item'" line (or its "Stage
    'name@item' didn't change, skipping" or "... is cached" line) to the next such line (or
    `end`), and the stages of a foreach are summed under their name."""
    setup = None
    starts: list[tuple[float, str]] = []
    for t, line in lines:
        if setup is None and line.startswith(_SETUP_DONE):
            setup = t
        m = _STAGE.search(line)
        if m:
            starts.append((t, m.group(1).split("@")[0]))
    out: dict[str, float] = {}
    for i, (t, name) in enumerate(starts):
        nxt = starts[i + 1][0] if i + 1 < len(starts) else end
        out[name] = out.get(name, 0.0) + (nxt - t)
    return setup, out


def _stop_on(*signals: int) -> dict:
    """Makes each of `signals` raise SystemExit, so that `finally` blocks run; returns the handlers
    it replaced (none outside the main thread, where Python cannot set one)."""
    def stop(signum, frame):
        raise SystemExit(128 + signum)

    if threading.current_thread() is not threading.main_thread():
        return {}
    return {sig: signal.signal(sig, stop) for sig in signals}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="lvd bench repro", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--source", type=Path, default=Path.cwd(), help="the repository to clone (default: here)")
    parser.add_argument("--workdir", type=Path, default=None, help="where to clone it (must not exist)")
    parser.add_argument("--keep", action="store_true", help="keep the clone, its .venv, data and models")
    parser.add_argument("--log", type=Path, default=None, help="also write the timestamped output here")
    parser.add_argument("--force", action=argparse.BooleanOptionalAction, default=True,
                        help="dvc repro --force: every stage runs (default); --no-force skips the up-to-date ones")
    parser.add_argument("--probe", action=argparse.BooleanOptionalAction, default=True,
                        help="run `lvd bench probe` before and after, and print the machine's speed (default)")
    args = parser.parse_args(argv)
    if args.workdir is not None and args.workdir.exists():
        raise LvdError(f"--workdir {args.workdir} exists; name a new directory")
    if not (args.source / "scripts" / "quickstart.sh").is_file():
        raise LvdError(f"--source {args.source}: no scripts/quickstart.sh (run it in the project's root)")
    env = {**os.environ, "DVC_NO_ANALYTICS": "1", "MLFLOW_DISABLE_TELEMETRY": "true"}
    env.pop("VIRTUAL_ENV", None)
    env.pop("LVD_ROOT", None)
    if sys.prefix != sys.base_prefix:  # run from a venv: the clone's set-up must not find its python first
        own = (Path(sys.prefix) / "bin").resolve()
        env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep) if p and Path(p).resolve() != own)
    lines: list[tuple[float, str]] = []
    log = None
    proc = None
    before = None
    failed = False
    handlers: dict = {}
    parent = Path(tempfile.mkdtemp(prefix="lvd-repro-")) if args.workdir is None else None
    work = args.workdir if args.workdir is not None else parent / "clone"
    try:
        log = args.log.open("w") if args.log is not None else None
        clone = subprocess.run(["git", "clone", "-q", str(args.source.resolve()), str(work)],
                               capture_output=True, text=True)
        if clone.returncode != 0:
            raise LvdError(f"--source {args.source}: git clone failed: {clone.stderr.strip()}")
        head = subprocess.run(["git", "-C", str(work), "rev-parse", "--short", "HEAD"], check=True,
                              capture_output=True, text=True).stdout.strip()
        print(f"lvd bench repro: a fresh clone of {args.source.resolve()} at {head} in {work}, "
              f"{os.cpu_count()} CPUs; bash scripts/quickstart.sh{' --force' if args.force else ''}", flush=True)
        before = _probe() if args.probe else None
        start = time.monotonic()
        # its own session, so that `finally` can stop dvc and its stages with it, whatever stops the
        # bench (Ctrl-C, an error, or SIGTERM/SIGHUP, which _stop_on turns into SystemExit)
        handlers = _stop_on(signal.SIGTERM, signal.SIGHUP)
        proc = subprocess.Popen(["bash", "scripts/quickstart.sh", *(["--force"] if args.force else [])], cwd=work,
                                env=env, text=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, bufsize=1,
                                start_new_session=True)
        assert proc.stdout is not None
        for raw in proc.stdout:
            t = time.monotonic() - start
            line = raw.rstrip("\n")
            lines.append((t, line))
            if log is not None:
                log.write(f"{t:9.1f} {line}\n")
            if _STAGE.search(line) or line.startswith(_SETUP_DONE):
                print(f"  {t:7.0f} s  {line}", flush=True)
        rc = proc.wait()
        end = time.monotonic() - start
        if rc != 0:
            failed = True
            tail = "\n".join(line for _, line in lines[-15:])
            where = f"; the whole output is in {args.log}" if args.log is not None else ""
            raise LvdError(f"quickstart.sh failed (exit {rc}) after {end:.0f} s; the clone is kept in {work}{where}:\n{tail}")
        if not any(line.startswith(_SETUP_DONE) for _, line in lines):
            failed = True
            raise LvdError(f"quickstart.sh printed no '{_SETUP_DONE}' line, so the set-up cannot be told from "
                           f"dvc repro; the clone is kept in {work}")
    finally:
        if proc is not None:
            for sig in handlers:  # a second signal must not cut the cleanup short
                signal.signal(sig, signal.SIG_IGN)
            stop_group(proc, grace=30.0)
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
        if log is not None:
            log.close()
        if not args.keep and not failed:
            shutil.rmtree(parent if parent is not None else work, ignore_errors=True)
    setup, stages = stage_seconds(lines, end)
    print("stage seconds (summed over domains):")
    for name, sec in sorted(stages.items(), key=lambda kv: -kv[1]):
        print(f"  {name:20s} {sec:7.0f}")
    assert setup is not None
    repro = end - setup
    print(f"set-up {setup:.0f} s; dvc repro {repro:.0f} s ({repro / 60:.1f} min); whole quick start {end:.0f} s",
          flush=True)
    if before is not None:
        after = _probe()
        print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} at the end; before the quick "
              f"start {before.line()}; after it {after.total_s:.2f} s", flush=True)
    return 0


def _probe():
    """Returns lvd bench probe's figures (lvdiffusor.bench.probe), printed as they come."""
    from lvdiffusor.bench.probe import probe

    result = probe()
    print(f"  {result.line()}", flush=True)
    return result


if __name__ == "__main__":
    sys.exit(main())
