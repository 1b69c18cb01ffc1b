"""Worker processes change nothing but the time: map_tasks keeps the order of its tasks and raises
the first failure, and the parallel backends (procedural VLM, pixel detector) write the same
bytes and detections with 1 and 2 workers."""

from __future__ import annotations

import hashlib

import pytest

from lvdiffusor.config import to_dict
from lvdiffusor.detect import make_detector
from lvdiffusor.jobs.detect import detect_files
from lvdiffusor.jobs.imagine import imagine_prompts
from lvdiffusor.prompting import make_prompts
from lvdiffusor.vlm import make_vlm
import lvdiffusor.workers as workers_module
from lvdiffusor.workers import balanced_workers, makespan, map_tasks, resolve_workers


def _square(x: int) -> int:
    return x * x


def _fail_on_three(x: int) -> int:
    if x == 3:
        raise ValueError(f"task {x} failed")
    return x


def test_results_keep_the_order_of_the_tasks(monkeypatch):
    monkeypatch.delenv("LVD_WORKERS", raising=False)
    seen = []
    assert map_tasks(_square, list(range(9)), 2, on_result=lambda i, r: seen.append((i, r))) == [k * k for k in range(9)]
    assert sorted(seen) == [(k, k * k) for k in range(9)]


def test_the_first_failure_is_raised_in_the_parent(monkeypatch):
    monkeypatch.delenv("LVD_WORKERS", raising=False)
    with pytest.raises(ValueError, match="task 3 failed"):
        map_tasks(_fail_on_three, list(range(6)), 2)


def test_the_environment_bounds_the_workers(monkeypatch):
    monkeypatch.setenv("LVD_WORKERS", "1")
    assert resolve_workers(0, 10) == 1 and resolve_workers(8, 10) == 1
    monkeypatch.delenv("LVD_WORKERS")
    assert resolve_workers(4, 3) == 3 and resolve_workers(0, 1) == 1 and resolve_workers(0, 50) >= 1


def test_makespan_shares_the_cores_among_the_running_tasks():
    assert makespan([1.0] * 9, 2, 2) == pytest.approx(5.0)  # five rounds, the last on one core
    assert makespan([1.0] * 9, 3, 2) == pytest.approx(4.5)  # three rounds of three at 2/3 speed
    assert makespan([1.0] * 4, 3, 2) == pytest.approx(2.5)  # the fourth task runs alone
    # three seeds of two sets of unequal size: two processes leave a core idle at the end
    assert makespan([55, 55, 55, 35, 35, 35], 2, 2) == pytest.approx(145.0)
    assert makespan([55, 55, 55, 35, 35, 35], 3, 2) == pytest.approx(135.0)
    assert makespan([], 2, 2) == 0.0


def test_balanced_workers_oversubscribes_only_where_the_work_ends_sooner(monkeypatch):
    monkeypatch.delenv("LVD_WORKERS", raising=False)
    monkeypatch.setattr(workers_module, "_cores", lambda: 2)
    assert balanced_workers(0, [1.0] * 9) == 3
    assert balanced_workers(0, [1.0] * 4) == 2 and balanced_workers(0, [1.0] * 36) == 2
    assert balanced_workers(0, [1350.0] * 3 + [879.0] * 3) == 3  # dinner_vanilla's benchmark and test split
    assert balanced_workers(0, [1108.0] * 3 + [1029.0] * 3) == 2  # nearly equal: not worth a process
    assert balanced_workers(0, [1.0]) == 1
    # a number given (params, LVD_WORKERS) is kept as it is
    assert balanced_workers(2, [1.0] * 9) == 2
    monkeypatch.setenv("LVD_WORKERS", "2")
    assert balanced_workers(0, [1.0] * 9) == 2


def test_map_tasks_with_costs_keeps_the_order(monkeypatch):
    monkeypatch.delenv("LVD_WORKERS", raising=False)
    assert map_tasks(_square, list(range(5)), 0, costs=[1.0] * 5) == [k * k for k in range(5)]
    with pytest.raises(ValueError, match="4 costs for 5 tasks"):
        map_tasks(_square, list(range(5)), 0, costs=[1.0] * 4)


def _digest(folder) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.glob("*.png"))}


def test_imagine_and_detect_are_the_same_with_two_workers(tmp_path, monkeypatch, params, office):
    import lvdiffusor.jobs.detect as detect_runner
    import lvdiffusor.jobs.imagine as vlm_runner

    monkeypatch.setattr(vlm_runner, "MIN_PER_WORKER", 8)
    monkeypatch.setattr(detect_runner, "MIN_PER_WORKER", 8)
    prompts = make_prompts(office, 0).head(40)
    vlm = make_vlm(to_dict(params.vlm), office)
    runs, images, found = {}, {}, {}
    for workers in ("1", "2"):
        monkeypatch.setenv("LVD_WORKERS", workers)
        folder = tmp_path / f"w{workers}"
        folder.mkdir()
        runs[workers] = imagine_prompts(vlm, prompts, folder, batch_size=8)
        images[workers] = _digest(folder)
        det = detect_files(sorted(folder.glob("*.png")), make_detector(to_dict(params.detector), office))
        found[workers] = {k: [(o.category, round(o.x, 6), round(o.y, 6)) for o in v] for k, v in det.detections.items()}
    assert len(images["1"]) == runs["1"].images == 40 - len(runs["1"].failures)
    assert images["1"] == images["2"]
    assert runs["1"].mistakes == runs["2"].mistakes and runs["1"].failures == runs["2"].failures
    assert [s.id for s in runs["1"].truth] == [s.id for s in runs["2"].truth]
    assert list(found["1"]) == list(found["2"]) and found["1"] == found["2"]


def test_a_stage_process_skips_the_garbage_collection_at_exit():
    # An atexit probe registered before stage_main runs after the handlers stage_main registers
    # (atexit is last in, first out), so it sees what Python's exit will do: with the objects
    # frozen, the final collection has nothing to walk (it took 1.5-3 s with MLflow's store loaded).
    import subprocess
    import sys
    from pathlib import Path

    code = (
        "import atexit, gc, sys\n"
        "atexit.register(lambda: print('frozen at exit:', gc.get_freeze_count() > 0, flush=True))\n"
        "from lvdiffusor.jobs.pipeline import stage_main\n"
        "sys.argv = ['stages/probe.py']\n"
        "stage_main('probe', lambda ctx: print('frozen in the body:', gc.get_freeze_count() > 0, flush=True),"
        " per_domain=False)\n"
    )
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines() == ["frozen in the body: False", "frozen at exit: True"]
