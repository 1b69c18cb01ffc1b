"""Processes and files left behind (issue 28, item 6): a stage's pool workers (and multiprocessing's
resource tracker) die with the stage, even a SIGKILLed one; the temp files and folders of a killed
write are removed by the next write of the same target, and a live writer's are left alone;
SIGTERM of an untracked stage is the same one-line interruption, exit 130, as of a tracked one;
a second writer of a folder that another process is writing fails in one line naming it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lvdiffusor import io
from lvdiffusor.errors import LvdError

ROOT = Path(__file__).resolve().parents[1]
DOMAIN = "office_vanilla"


def _env(**extra: str) -> dict[str, str]:
    """The environment of a child process: it imports the lvdiffusor that this process imports."""
    import lvdiffusor

    env = dict(os.environ)
    env.pop("LVD_ROOT", None)
    env["PYTHONPATH"] = os.pathsep.join([str(Path(lvdiffusor.__file__).parents[1]), env.get("PYTHONPATH", "")])
    return env | extra


def _start_time(pid: int) -> str | None:
    """Returns the start time of a live (not zombie) process, None when it is gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat.rpartition(")")[2].split()
    return None if fields[0] in ("Z", "X") else fields[19]


def _descendants(pid: int) -> dict[int, str]:
    """Returns {pid: start time} of every process under `pid` (from /proc)."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                parents[int(entry.name)] = int((entry / "stat").read_text().rpartition(")")[2].split()[1])
            except (OSError, ValueError, IndexError):
                continue
    found, todo = {}, [pid]
    while todo:
        p = todo.pop()
        for child, parent in parents.items():
            if parent == p and child not in found:
                start = _start_time(child)
                if start is not None:
                    found[child] = start
                    todo.append(child)
    return found


def _still_there(procs: dict[int, str]) -> list[int]:
    return [p for p, start in procs.items() if _start_time(p) == start]


def _wait_for(cond, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.2)


def _end(procs: dict[int, str]) -> None:
    """Kills what the test started and is still running (only those very processes)."""
    for p in _still_there(procs):
        try:
            os.kill(p, signal.SIGKILL)
        except ProcessLookupError:
            pass


NAPPING_POOL = """
import os, sys, time
from pathlib import Path
from lvdiffusor.workers import map_tasks


def nap(k):
    Path(os.environ["PIDS"], str(os.getpid())).touch()
    time.sleep(300)
    return k


if __name__ == "__main__":
    map_tasks(nap, [0, 1], 2)
"""


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_pool_workers_and_the_resource_tracker_die_with_a_killed_stage(tmp_path):
    script = tmp_path / "pool.py"
    script.write_text(NAPPING_POOL)
    pids = tmp_path / "pids"
    pids.mkdir()
    proc = subprocess.Popen([sys.executable, str(script)], env=_env(PIDS=str(pids), LVD_WORKERS="2"),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    children: dict[int, str] = {}
    try:
        _wait_for(lambda: len(list(pids.iterdir())) == 2 or proc.poll() is not None, 240, "two workers")
        assert proc.poll() is None, proc.stderr.read().decode()
        children = _descendants(proc.pid)
        workers = {int(p.name) for p in pids.iterdir()}
        assert workers <= set(children), (workers, children)
        assert len(children) >= 3  # the two workers and the resource tracker
        proc.kill()
        proc.wait(timeout=60)
        deadline = time.monotonic() + 30
        while _still_there(children) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not _still_there(children), f"outlived their killed parent: {_still_there(children)}"
    finally:
        proc.kill()
        proc.wait(timeout=60)
        _end(children)


def _dead_pid() -> int:
    child = subprocess.Popen(["true"])
    child.wait()
    return child.pid


def test_a_killed_writes_temps_are_removed_by_the_next_write_and_a_live_ones_kept(tmp_path, monkeypatch):
    monkeypatch.setattr(io, "STALE_AGE", 2.0)
    target = tmp_path / "out.json"
    dead, live = _dead_pid(), os.getpid()
    stale = tmp_path / f".out.json.{io.temp_tag(dead)}.abcd1234.json"
    stale_dir = tmp_path / f".out.json.{io.temp_tag(dead)}.efgh5678"  # a folder's temp of a dead writer
    alive = tmp_path / f".out.json.{io.temp_tag(live)}.ijkl9012.json"
    alien = tmp_path / f".out.json.{dead}-00000000.mnop3456.json"  # another machine's (a shared filesystem)
    legacy_old = tmp_path / ".out.json.qrst7890.json"  # a temp named before the pid was in the name
    legacy_new = tmp_path / ".out.json.uvwx1234.json"
    other = tmp_path / f".other.json.{io.temp_tag(dead)}.yzab5678.json"  # another target's: its own write cleans it
    legacy_old.write_text("partial")
    time.sleep(io.STALE_AGE + 1)  # older than STALE_AGE; the others are younger
    for p in (stale, alive, alien, legacy_new, other):
        p.write_text("partial")
    stale_dir.mkdir()
    (stale_dir / "x.png").write_bytes(b"partial")
    io.write_json(target, {"a": 1})
    assert target.read_text() == '{\n  "a": 1\n}\n'
    left = {p.name for p in tmp_path.iterdir()}
    assert not {stale.name, stale_dir.name, legacy_old.name} & left, left
    # A live writer's, another machine's, one too young to judge, and another target's stay.
    assert left == {"out.json", alive.name, alien.name, legacy_new.name, other.name}
    io.write_json(tmp_path / "other.json", {})
    assert other.name not in {p.name for p in tmp_path.iterdir()}


def test_a_temp_of_a_pid_that_a_later_process_took_is_stale():
    now = time.time()
    assert io._owner_alive(os.getpid(), now)  # this process wrote it
    assert not io._owner_alive(os.getpid(), now - 86400)  # a process of this pid that ended before this one began
    assert not io._owner_alive(_dead_pid(), now)


def test_a_killed_folder_write_is_cleaned_and_a_half_swapped_folder_restored(tmp_path):
    target = tmp_path / "images"
    dead = _dead_pid()
    temp = tmp_path / f".images.{io.temp_tag(dead)}.abcd1234"
    temp.mkdir()
    (temp / "half.png").write_bytes(b"partial")
    # Killed between the two renames of the swap: the previous folder is in its `.old` name.
    old = tmp_path / f".images.{io.temp_tag(dead)}.efgh5678.old"
    old.mkdir()
    (old / "prev.png").write_bytes(b"previous")
    with pytest.raises(RuntimeError):
        with io.atomic_dir(target) as tmp:
            (tmp / "new.png").write_bytes(b"new")
            raise RuntimeError("the write fails")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["images"]
    assert [p.name for p in target.iterdir()] == ["prev.png"]  # the previous folder is back whole
    with io.atomic_dir(target) as tmp:
        (tmp / "new.png").write_bytes(b"new")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["images"]
    assert [p.name for p in target.iterdir()] == ["new.png"]


PROBE_STAGE = """
import os, time
from lvdiffusor.io import atomic_dir
from lvdiffusor.jobs.pipeline import stage_main
from lvdiffusor.jobs.tracking import stage_run
from lvdiffusor.workers import map_tasks


def nap(k):
    time.sleep(300)
    return k


def body(ctx):
    with stage_run("probe", ctx.domain.name, ctx.params, logged={}):
        with atomic_dir(os.environ["OUT"]) as tmp:
            (tmp / "half.png").write_bytes(b"partial")
            print("writing", flush=True)
            map_tasks(nap, [0, 1], 2)


if __name__ == "__main__":
    stage_main("probe", body)
"""


def test_sigterm_of_an_untracked_stage_is_an_interruption(tmp_path):
    """A stage with a pool, writing a folder, untracked (LVD_TRACKING=0): SIGTERM ends it at once
    with its one line and exit 130, its temp folder and its workers gone."""
    script = tmp_path / "probe.py"
    script.write_text(PROBE_STAGE)
    target = tmp_path / "images"
    out, err_file = tmp_path / "stdout", tmp_path / "stderr"
    # Files, not pipes: a worker left behind would hold a pipe open, and reading it would hang.
    with out.open("w") as stdout, err_file.open("w") as stderr:
        proc = subprocess.Popen([sys.executable, str(script), "--domain", DOMAIN, "--params", str(ROOT / "params.yaml")],
                                cwd=tmp_path, env=_env(LVD_TRACKING="0", LVD_WORKERS="2", OUT=str(target)),
                                stdout=stdout, stderr=stderr)
    children: dict[int, str] = {}
    try:
        _wait_for(lambda: out.read_text() == "writing\n" or proc.poll() is not None, 240, "the stage to write")
        assert proc.poll() is None, err_file.read_text()
        _wait_for(lambda: len(_descendants(proc.pid)) >= 3, 240, "the pool")
        children = _descendants(proc.pid)
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=120)
        err = err_file.read_text()
        assert proc.returncode == 130, err
        assert err.strip().splitlines()[-1] == "probe: interrupted" and "Traceback" not in err, err
        assert sorted(p.name for p in tmp_path.iterdir()) == ["probe.py", "stderr", "stdout"]  # no temp folder left
        _wait_for(lambda: not _still_there(children), 30, "the workers to end")
    finally:
        proc.kill()
        proc.wait(timeout=60)
        _end(children)


HOLDER = """
import sys, time
from lvdiffusor.io import atomic_dir

with atomic_dir(sys.argv[1]) as tmp:
    (tmp / "theirs.png").write_bytes(b"theirs")
    print("writing", flush=True)
    time.sleep(300)
"""


def test_a_second_imagine_run_meanwhile_fails_in_one_line_naming_the_first(tmp_path, params, office):
    from lvdiffusor.config import to_dict
    from lvdiffusor.data import PROMPTS_SCHEMA, write_table
    from lvdiffusor.jobs.imagine import imagine
    from lvdiffusor.paths import Paths
    from lvdiffusor.prompting import make_prompts

    paths = Paths(tmp_path, office.name)
    write_table(make_prompts(office, 0).head(3), paths.prompts, PROMPTS_SCHEMA)
    paths.images.mkdir(parents=True)
    (paths.images / "previous.png").write_bytes(b"previous")
    script = tmp_path / "holder.py"
    script.write_text(HOLDER)
    # The first run, busy writing the domain's images (what imagine does inside atomic_dir).
    first = subprocess.Popen([sys.executable, str(script), str(paths.images)], env=_env(), stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        assert first.stdout.readline() == "writing\n", first.communicate(timeout=60)[1]
        with pytest.raises(LvdError) as caught:
            imagine(to_dict(params.vlm), office, paths)
        line = str(caught.value)
        assert "\n" not in line
        assert line == (f"another imagine run of domain {office.name} (pid {first.pid}) is writing {paths.images}; "
                        "wait for it to end or stop it"), line
        assert [p.name for p in paths.images.iterdir()] == ["previous.png"]
        theirs = [p for p in paths.data.iterdir() if p.name.startswith(".images.")]
        assert len(theirs) == 1 and (theirs[0] / "theirs.png").exists()  # the live writer's temp is left alone
    finally:
        first.kill()
        first.communicate(timeout=60)
    # Once the first is gone (killed here), the next run cleans its temp and writes.
    imagine(to_dict(params.vlm), office, paths)
    assert not [p for p in paths.data.iterdir() if p.name.startswith(".")]
    assert "previous.png" not in {p.name for p in paths.images.iterdir()}


def test_one_process_writing_a_folder_twice_at_once_is_refused_too(tmp_path):
    with io.atomic_dir(tmp_path / "f"):
        with pytest.raises(LvdError, match=r"is writing .*/f; wait for it to end or stop it"):
            with io.atomic_dir(tmp_path / "f"):
                pass
    with io.atomic_dir(tmp_path / "f") as tmp:  # free again
        (tmp / "x").write_text("x")
    assert (tmp_path / "f" / "x").exists()
