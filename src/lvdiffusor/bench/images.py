"""`lvd bench images [--count N] [--domain D] [--repeats R] [--prompts-seed S] [--orientations on|off]`:
images/s of imagine, of detect, and of the two together, at the default resolution (params.yaml's
vlm and detector groups), and the detector's precision, recall and category accuracy on those
images against what the procedural VLM drew (IoU >= 0.5; overall and on objects that overlap no
other). `--prompts-seed` draws the prompts with another seed than params.yaml's (one no pipeline
run uses, for measuring without touching the pipeline's test scenes); `--orientations` draws with
the procedural VLM's orientations on or off whatever params.yaml says:

    lvd bench images --count 120 --repeats 1 --prompts-seed 777001 --orientations off
    lvd bench images --count 120 --repeats 1 --prompts-seed 777001 --orientations on

Each figure is the median of R timed passes over the same N prompts, after one warm-up pass
(which fills the renderer's texture caches), all measured in this one run, per wall-clock
second and per CPU second of this process (the steadier figure on a shared machine). The last line
weighs the domains by their number of prompts: the time to imagine and detect the default
data set.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Callable, Sequence

from lvdiffusor.config import load_params, to_dict
from lvdiffusor.detect import make_detector, score_scenes
from lvdiffusor.domains import load_domain
from lvdiffusor.prompting import make_prompts
from lvdiffusor.vlm import make_vlm


def median_rate(work: Callable[[], int], repeats: int) -> tuple[float, float]:
    """Returns the median items per wall-clock second and per CPU second of this process of
    `work` (which returns how many items it did) over repeats. On a shared machine the second
    is the steadier figure: it does not count the time other processes hold the cores."""
    work()  # warm-up
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        n = work()
        wall.append(n / (time.perf_counter() - start))
        cpu.append(n / max(time.process_time() - start_cpu, 1e-9))
    return statistics.median(wall), statistics.median(cpu)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="lvd bench images",
        description="images/s of imagine, of detect and of both at the default resolution, and the "
        "detector's precision, recall and category accuracy on the same images",
    )
    parser.add_argument("--count", type=int, default=40, help="images per pass")
    parser.add_argument("--domain", action="append", help="a domain (repeatable; default: all four)")
    parser.add_argument("--repeats", type=int, default=3, help="timed passes (the median is printed)")
    parser.add_argument("--prompts-seed", type=int, default=None, help="the prompts' seed (default: params.yaml seed)")
    parser.add_argument("--orientations", choices=("on", "off"), default=None,
                        help="the procedural VLM's vlm.orientations (default: params.yaml's)")
    args = parser.parse_args(argv)
    params = load_params()
    total_images, total_seconds, total_cpu = 0, 0.0, 0.0
    for name in args.domain or list(params.domain_names):
        domain = load_domain(params, name)
        table = make_prompts(domain, int(params.seed) if args.prompts_seed is None else args.prompts_seed)
        prompts = table["prompt"].head(args.count).tolist()
        seeds = table["seed"].head(args.count).tolist()
        vlm_cfg = to_dict(params.vlm)
        if args.orientations is not None:
            if vlm_cfg.get("name") != "procedural":
                parser.error(f"--orientations is the procedural VLM's; params.yaml's vlm is {vlm_cfg.get('name')!r}")
            vlm_cfg["orientations"] = args.orientations == "on"
        vlm = make_vlm(vlm_cfg, domain)
        detector = make_detector(to_dict(params.detector), domain)
        generated = vlm.generate(prompts, seeds)
        images = [g.image for g in generated]

        def imagine() -> int:
            return len(vlm.generate(prompts, seeds))

        def detect() -> int:
            return len([detector.detect(im) for im in images])

        def both() -> int:
            return len([detector.detect(g.image) for g in vlm.generate(prompts, seeds)])

        (wi, ci), (wd, cd), (wb, cb) = (median_rate(f, args.repeats) for f in (imagine, detect, both))
        w, h = images[0].size
        print(
            f"{name:18s} {w}x{h}: images/s (wall, per CPU second) imagine {wi:6.1f} {ci:6.1f} | "
            f"detect ({detector.name}) {wd:6.1f} {cd:6.1f} | both {wb:6.1f} {cb:6.1f} "
            f"(medians of {args.repeats} x {len(prompts)})"
        )
        if all(g.truth is not None for g in generated):
            q = score_scenes([g.truth for g in generated], [detector.detect(im) for im in images]).summary()
            print(
                f"{'':18s} detector vs what was drawn: precision {q['precision']:.3f}, recall {q['recall']:.3f}, "
                f"category accuracy {q['category_accuracy']:.3f}; objects overlapping no other: recall "
                f"{q['recall_isolated']:.3f}, category accuracy {q['category_accuracy_isolated']:.3f} "
                f"({q['truth']} objects, {q['truth_isolated']} non-overlapping)"
            )
        total_images += len(table)
        total_seconds += len(table) / wb
        total_cpu += len(table) / cb
    print(
        f"default data set: {total_images} images imagined and detected in {total_seconds:.0f} s wall "
        f"({total_images / total_seconds:.1f} images/s), {total_cpu:.0f} CPU s ({total_images / total_cpu:.1f} images/s)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
