"""Independent tasks of one stage in worker processes, the same results with any number of them.

DVC runs one stage at a time, so a stage with many independent pieces of work (the models of a
domain: variants x seeds) uses the machine's cores itself. Each task must be a pure function of
its argument; results come back in the order of the tasks whatever the number of workers, and
the first failure cancels what has not started and is raised in the parent.

Workers are spawned, not forked (the parent may have run torch, whose OpenMP pool a forked child
must not inherit), and see LVD_WORKERS=1, so nothing they call opens a pool of its own.

Workers die with their parent: a stage killed outright (SIGKILL, a crash) leaves no worker behind
(nor multiprocessing's resource tracker, which ends when the last of them has), and an
interrupted one (Ctrl-C, SIGTERM: KeyboardInterrupt) ends its workers before it exits instead of
waiting for their tasks. Ctrl-C, which the terminal sends to the whole process group, is left
to the parent.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from tqdm import tqdm

T = TypeVar("T")
R = TypeVar("R")

ENV = "LVD_WORKERS"  # overrides the configured number (1 in worker processes: no nested pools)


def resolve_workers(configured: int, tasks: int) -> int:
    """Returns how many worker processes to use: `configured` (0: one per CPU core available),
    or LVD_WORKERS when set, never more than `tasks`; 1 means in this process."""
    import multiprocessing

    if multiprocessing.get_start_method(allow_none=True) not in (None, "fork", "spawn", "forkserver"):
        return 1  # a worker of another pool (Hydra's joblib launcher runs jobs in loky workers): it is the parallelism
    env = os.environ.get(ENV, "").strip()
    n = int(env) if env.isdigit() else int(configured)
    if n <= 0:
        n = _cores()
    return max(1, min(n, tasks))


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def makespan(costs: Sequence[float], workers: int, cores: int) -> float:
    """Returns when the last of `costs` ends (in their units) with `workers` processes taking the tasks in
    order, each as one ends (as map_tasks hands them out), on `cores` cores shared evenly: k running
    tasks advance at min(1, cores / k) each."""
    queue, running, now = list(map(float, costs)), [], 0.0
    while queue or running:
        while queue and len(running) < workers:
            running.append(queue.pop(0))
        rate = min(1.0, cores / len(running))
        step = min(running) / rate
        now += step
        running = [r - step * rate for r in running]
        running = [r for r in running if r > 1e-9 * max(1.0, now)]
    return now


# Another process over the cores must end the work this much sooner to be used: each costs its start
# (an interpreter, torch) and a share of the caches.
OVERSUBSCRIBE_GAIN = 0.05


def balanced_workers(configured: int, costs: Sequence[float]) -> int:
    """Returns how many processes to run tasks of these relative `costs` in: resolve_workers(configured,
    tasks) unless that is the automatic one per core (configured 0, no LVD_WORKERS), which becomes up to
    twice the cores where `makespan` ends sooner by more than OVERSUBSCRIBE_GAIN. Nine equal models on two
    cores take five rounds with two processes and the time of 4.5 with three; a stage's tasks of unequal
    size (a benchmark of 32 scenes and a test split of 30) leave a core idle at the end the same way."""
    n = resolve_workers(configured, len(costs))
    if n <= 1 or configured > 0 or os.environ.get(ENV, "").strip().isdigit():
        return n
    cores = _cores()
    one_per_core = makespan(costs, n, cores)
    best, best_time = n, one_per_core
    for w in range(n + 1, min(2 * cores, len(costs)) + 1):
        t = makespan(costs, w, cores)
        if t < best_time:  # the fewest processes of the soonest end
            best, best_time = w, t
    return best if best_time < one_per_core * (1.0 - OVERSUBSCRIBE_GAIN) else n


def freeze_at_exit() -> None:
    """Makes this process skip the garbage collection that Python runs as it exits.

    That last collection walks every object the imports made, and MLflow's SQLAlchemy store alone
    makes it take 1.5-3 s, in every stage and every worker process. At exit the outputs are
    written and closed, and atexit handlers (registered after this one, so run before it) have
    flushed the logs; the objects it would free go back to the system with the process.
    """
    import atexit
    import gc

    atexit.register(gc.freeze)


_PR_SET_PDEATHSIG = 1  # linux/prctl.h
PARENT_POLL_S = 1.0  # how often a worker looks whether its parent is still there


def _die_with(parent: int) -> None:
    """Makes this process end when process `parent` (the one that started it) does.

    On Linux the kernel sends SIGKILL at the parent's death (prctl PR_SET_PDEATHSIG); a thread
    also polls os.getppid() (an orphan is handed to another process), for other systems and for
    a worker busy in code that holds the GIL no longer than a poll. A parent already gone before
    either was set is seen at once."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="lvd-parent-watch", daemon=True).start()


def _start_worker(parent: int) -> None:
    _die_with(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle (it ends the pool)
    os.environ[ENV] = "1"
    freeze_at_exit()


def _end_workers(pool: Any) -> None:
    """Terminates the worker processes of a ProcessPoolExecutor (their running tasks die)."""
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        try:
            proc.terminate()
        except (OSError, ValueError, AttributeError):
            pass  # gone already


def map_tasks(fn: Callable[[T], R], tasks: Sequence[T], workers: int, desc: str | None = None,
              on_result: Callable[[int, R], Any] | None = None, costs: Sequence[float] | None = None) -> list[R]:
    """Returns [fn(t) for t in tasks], computed in `resolve_workers(workers, len(tasks))` processes, or
    with the tasks' relative `costs` in `balanced_workers(workers, costs)`.

    `fn` must be a module-level function (it is pickled by reference). `on_result(i, r)` is called
    in the parent as each task finishes (in completion order), e.g. to log it.
    """
    if costs is not None and len(costs) != len(tasks):
        raise ValueError(f"{len(costs)} costs for {len(tasks)} tasks")
    n = resolve_workers(workers, len(tasks)) if costs is None else balanced_workers(workers, costs)
    results: list[Any] = [None] * len(tasks)
    bar = tqdm(total=len(tasks), desc=desc, disable=None, leave=False)
    try:
        if n == 1:
            for i, t in enumerate(tasks):
                results[i] = fn(t)
                if on_result is not None:
                    on_result(i, results[i])
                bar.update()
            return results
        import multiprocessing
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

        pool = ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn"), initializer=_start_worker,
                                   initargs=(os.getpid(),))
        try:
            futures = {pool.submit(fn, t): i for i, t in enumerate(tasks)}
            pending = set(futures)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)  # log each as it ends
                for f in done:
                    err = f.exception()
                    if err is not None:
                        raise err
                    i = futures[f]
                    results[i] = f.result()
                    if on_result is not None:
                        on_result(i, results[i])
                    bar.update()
        except (KeyboardInterrupt, SystemExit):
            _end_workers(pool)  # interrupted: its running tasks are not waited for
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        return results
    finally:
        bar.close()
