"""The test sets a job scores (both per domain: the pipeline's test split and the hand-made
benchmark), and the map of a job's work over seeds and test sets in worker processes."""

from __future__ import annotations

from lvdiffusor.dataset_variants import VARIANTS
from lvdiffusor.evaluation.config import load_eval_config
from lvdiffusor.evaluation.testset import load_test_sets
from lvdiffusor.names import BENCHMARK
from lvdiffusor.scene import Scene
from lvdiffusor.workers import map_tasks


def stage_test_sets(params, domain, paths) -> dict[str, list[Scene]]:
    """Returns load_test_sets() of a stage: the dataset variants and benchmark of `paths` (a
    jobs.pipeline.Paths), with params `eval.benchmark_scenes`."""

    ev = load_eval_config(params["eval"])
    return load_test_sets(domain, {v: paths.dataset(v) for v in VARIANTS}, paths.benchmark, ev.benchmark_scenes)


def test_set_cost(scenes) -> float:
    """Returns the relative cost of a job's work on a test set: the sum of its scenes' squared object
    counts (a score network's messages grow so, and a DALL-E-Bot-style goal's images with the objects an
    image may miss). Only the number of processes depends on it (lvdiffusor.workers.balanced_workers)."""
    return float(sum(len(s.objects) ** 2 for s in scenes))


def map_seeds_and_test_sets(fn, args: tuple, seeds, names, workers: int, desc: str, finish,
                            costs=None) -> None:
    """Runs fn((*args, seed, name)) for every seed and test set as its own task in `workers`
    processes (lvdiffusor.workers.map_tasks; a single task runs here, so that it may use the
    processes itself), the benchmark's set first, as the larger one. `finish(seed, {name: result})`
    is called in this process as soon as every test set of a seed is done. `costs` ({name: cost},
    test_set_cost) lets the automatic number of processes balance sets of unequal size."""
    order = sorted(names, key=lambda n: n != BENCHMARK)
    tasks = [(*args, s, name) for name in order for s in seeds]
    done: dict = {s: {} for s in seeds}

    def collect(i: int, result) -> None:
        seed, name = tasks[i][-2], tasks[i][-1]
        done[seed][name] = result
        if len(done[seed]) == len(names):
            finish(seed, {n: done[seed].pop(n) for n in names})

    map_tasks(fn, tasks, workers if len(tasks) > 1 else 1, desc=desc, on_result=collect,
              costs=None if costs is None else [float(costs[t[-1]]) for t in tasks])
