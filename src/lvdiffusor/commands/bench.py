"""`lvd bench TARGET [options]`: prints speed figures measured on this machine, in one run.

Targets: images (imagine + detect images/s), diffusion (training scenes/s, solver layouts/s,
NFE, fraction of matmul peak), sim (episodes per minute), kde (seconds per density), repro (the
quick start's `dvc repro` on a fresh clone, per stage and whole). Each target is a module with
main(argv) -> exit code, imported only when chosen; `lvd bench TARGET --help` lists its options.
"""

from __future__ import annotations

import argparse
import importlib
import statistics
import time
from collections.abc import Callable

NAME = "bench"
HELP = "benchmarks: images, diffusion, capacity, sim, llm, kde, repro"

TARGETS = {
    "images": ("lvdiffusor.detect.bench", "imagine + detect throughput (images/s)"),
    "diffusion": ("lvdiffusor.diffusion.bench", "training, solver and forward-pass throughput"),
    "capacity": ("lvdiffusor.diffusion.capacity", "network and training settings scored on a val split, with their training time"),
    "sim": ("lvdiffusor.sim.bench", "pybullet rearrangement episodes per minute"),
    "llm": ("lvdiffusor.llm.bench", "refinement and text-only layouts per scene, embedded and over HTTP"),
    "kde": ("lvdiffusor.evaluation.bench", "KDE densities on the grid: windowed against every pair (scipy)"),
    "repro": ("lvdiffusor.repro_bench", "the quick start on a fresh clone: set-up, each stage and the whole dvc repro"),
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("target", choices=sorted(TARGETS), help="what to measure")
    p.add_argument("options", nargs=argparse.REMAINDER, help="passed to the target")


def run(args: argparse.Namespace) -> int:
    module = importlib.import_module(TARGETS[args.target][0])
    return int(module.main(list(args.options)) or 0)


def median_seconds(fn: Callable[[], object], repeats: int) -> float:
    """Returns the median wall-clock seconds of `repeats` calls of fn() (the targets' timer)."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)
