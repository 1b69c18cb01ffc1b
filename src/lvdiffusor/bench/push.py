"""`lvd bench push`: the collision guidance's push per call, on axis-aligned boxes (a position-only
model's CollisionGuidance) against the separating-axis push on turned boxes of the torch loop
(lvdiffusor.diffusion.separating_axes.TurnedPairs, its pairs measured once per projection and
outside the timing, as the guidance measures them), both with the workspace term, for one scene
and for a batch, on one thread unless told; medians of repeated rounds in one run, and their ratio.
A batch as small as one goal projects in numpy instead (DensePairs), which `lvd bench diffusion`
times within the solve.

The boxes are a domain's sizes drawn at random places and yaws in its workspace, 8 to a scene:
about the crowding of a goal early in the guided part of sampling, where most pairs are apart.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import numpy as np
import torch

from lvdiffusor.bench.timer import median_seconds
from lvdiffusor.config import load_params, to_dict
from lvdiffusor.diffusion.batching import PaddedScenes
from lvdiffusor.diffusion.guidance import CollisionGuidance
from lvdiffusor.diffusion.sampler_config import GuidanceConfig
from lvdiffusor.diffusion.separating_axes import PairList, footprint_half, reach_push
from lvdiffusor.domains import load_domain


def _batch(domain, scenes: int, objects: int, rng: np.random.Generator):
    half = np.asarray(domain.ws.half_extent, dtype=np.float64)
    cats = rng.integers(len(domain.categories), size=(scenes, objects))
    lo = np.array([[domain.vocabulary[c].width[0], domain.vocabulary[c].height[0]] for c in domain.categories])
    hi = np.array([[domain.vocabulary[c].width[1], domain.vocabulary[c].height[1]] for c in domain.categories])
    sizes = rng.uniform(lo[cats], hi[cats])
    p = rng.uniform(-half, half, size=(scenes, objects, 2)) * 0.8
    yaw = rng.uniform(-np.pi, np.pi, size=(scenes, objects))
    f = torch.float32
    return (torch.as_tensor(p, dtype=f), torch.as_tensor(yaw, dtype=f), torch.as_tensor(sizes, dtype=f),
            torch.as_tensor(cats), torch.as_tensor(half, dtype=f))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="lvd bench push", description=__doc__)
    parser.add_argument("--domain", default="office_vanilla")
    parser.add_argument("--scenes", default="1,300", help="batch sizes, comma-separated")
    parser.add_argument("--objects", type=int, default=8)
    parser.add_argument("--calls", type=int, default=200, help="calls per round")
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    params = load_params()
    domain = load_domain(params, args.domain)
    cfg = GuidanceConfig.from_mapping(to_dict(params.sampler).get("guidance"))
    if cfg is None:
        parser.error("params.yaml's sampler.guidance is off (weight 0): nothing to measure")
    print(f"push per call, {args.domain}, {args.objects} objects a scene, {args.threads} thread(s), "
          f"median of {args.rounds} rounds of {args.calls} calls")
    for scenes in (int(s) for s in args.scenes.split(",")):
        p, yaw, sizes, cats, half = _batch(domain, scenes, args.objects, np.random.default_rng(0))
        mask = torch.ones(scenes, args.objects, dtype=torch.bool)
        batch = PaddedScenes(p / half, sizes / half, cats, mask, mask.sum(1).numpy(), torch.ones_like(cats))
        stacked = torch.zeros(len(domain.categories), len(domain.categories), dtype=torch.bool)
        guide = CollisionGuidance(cfg, batch, tuple(half.tolist()), stacked)

        def aligned():
            return guide._push(p, guide.touch, guide.pair_ok, guide.reach, guide.mask)

        # What the guidance's torch loop does each iteration: the pairs measured once per projection
        # at the estimate's yaws (outside the timing, as there), then the push at the centres.
        pairs = PairList.of(guide.pair_ok).turned(yaw, sizes, cfg.clearance)
        inside = half - footprint_half(sizes, yaw) - cfg.inset

        def turned():
            return (pairs.push(p) + reach_push(p, inside)) * guide.mask

        def per_call(fn) -> float:
            return median_seconds(lambda: [fn() for _ in range(args.calls)], args.rounds) / args.calls

        a, t = per_call(aligned), per_call(turned)
        print(f"{scenes:5d} scenes: axis-aligned {a * 1e3:7.3f} ms, separating axes (turned) {t * 1e3:7.3f} ms: "
              f"{t / a:5.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
