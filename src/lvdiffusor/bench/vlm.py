"""`python -m lvdiffusor.bench.vlm`: images/s of the VLM alone, medians of repeated rounds.

Prints, per domain, the median images/s of `generate` and of generate + PNG encoding (what
the imagine stage does per scene), at the resolution of params.yaml's vlm group.
"""

from __future__ import annotations

import argparse
import io
import statistics
import time
from typing import Sequence

from lvdiffusor.config import load_params, to_dict
from lvdiffusor.domains import load_domain
from lvdiffusor.prompting import make_prompts
from lvdiffusor.vlm import make_vlm


def measure(vlm, prompts: Sequence[str], seeds: Sequence[int], rounds: int, encode: bool) -> float:
    """Returns the median images/s over `rounds` passes over the prompts (after one warm-up)."""
    rates = []
    for r in range(rounds + 1):
        start = time.perf_counter()
        for g in vlm.generate(list(prompts), list(seeds)):
            if encode:
                g.image.save(io.BytesIO(), format="PNG", compress_level=1)
        if r:  # the first pass fills the texture caches
            rates.append(len(prompts) / (time.perf_counter() - start))
    return statistics.median(rates)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m lvdiffusor.bench.vlm", description=__doc__)
    parser.add_argument("--images", type=int, default=40, help="images per round")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--domains", nargs="*", default=None)
    args = parser.parse_args(argv)
    params = load_params()
    cfg = to_dict(params.vlm)
    for name in args.domains or list(params.domain_names):
        domain = load_domain(params, name)
        table = make_prompts(domain, int(params.seed)).head(args.images)
        vlm = make_vlm(cfg, domain)
        gen = measure(vlm, table["prompt"], table["seed"], args.rounds, encode=False)
        full = measure(vlm, table["prompt"], table["seed"], args.rounds, encode=True)
        w, h = getattr(vlm, "frame").size_px if hasattr(vlm, "frame") else (0, 0)
        print(f"{name:18s} vlm={cfg['name']} {w}x{h}: generate {gen:6.1f} images/s (median of {args.rounds}), "
              f"generate+png {full:6.1f} images/s; png costs {100 * (gen / full - 1):.0f}%")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
