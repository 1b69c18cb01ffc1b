"""`lvd bench TARGET [options]`: prints speed figures measured on this machine, in one run.

Targets: images (imagine + detect images/s), vlm (the VLM alone), diffusion (training scenes/s, solver layouts/s,
NFE, fraction of matmul peak), sim (episodes per minute), kde (seconds per density), push (the
guidance's push on axis-aligned and on turned boxes), orientation (the yaw in the model's state,
scored on a val split), joint (one model for many functions, scored on the val splits), repro (the
quick start's `dvc repro` on a fresh clone, per stage and whole), probe (the machine's speed at a fixed
piece of the pipeline's kind of work, to compare wall-clock figures across machines). Each target is a module of
lvdiffusor.bench with main(argv) -> exit code, imported only when chosen; `lvd bench TARGET --help` lists its options.
"""

from __future__ import annotations

import argparse
import importlib

NAME = "bench"
HELP = "benchmarks: images, vlm, diffusion, capacity, sim, llm, kde, push, orientation, joint, repro, probe"

TARGETS = {
    "images": ("lvdiffusor.bench.images", "imagine + detect throughput (images/s)"),
    "vlm": ("lvdiffusor.bench.vlm", "images/s of the VLM alone, with and without PNG encoding"),
    "diffusion": ("lvdiffusor.bench.diffusion", "training, solver and forward-pass throughput"),
    "capacity": ("lvdiffusor.bench.capacity", "network and training settings scored on a val split, with their training time"),
    "sim": ("lvdiffusor.bench.sim", "pybullet rearrangement episodes per minute"),
    "llm": ("lvdiffusor.bench.llm", "refinement and text-only layouts per scene, embedded and over HTTP"),
    "kde": ("lvdiffusor.bench.kde", "KDE densities on the grid: windowed against every pair (scipy)"),
    "push": ("lvdiffusor.bench.push", "the guidance's push per call: axis-aligned boxes against turned ones"),
    "orientation": ("lvdiffusor.bench.orientation", "the yaw in the model's state (none, embedded, wrapped) on a val split"),
    "joint": ("lvdiffusor.bench.joint", "one model for many functions against a model per domain, on the val splits"),
    "repro": ("lvdiffusor.bench.repro", "the quick start on a fresh clone: set-up, each stage and the whole dvc repro"),
    "probe": ("lvdiffusor.bench.probe", "the machine's speed at a fixed piece of training and image work (one thread)"),
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("target", choices=sorted(TARGETS), help="what to measure")
    p.add_argument("options", nargs=argparse.REMAINDER, help="passed to the target")


def run(args: argparse.Namespace) -> int:
    module = importlib.import_module(TARGETS[args.target][0])
    return int(module.main(list(args.options)) or 0)

