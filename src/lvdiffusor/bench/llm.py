"""`lvd bench llm` (or `python -m lvdiffusor.bench.llm`): the LLM step's speed on this machine.

For each domain, on the procedural VLM's scenes (its drawn layouts stand in for detections, so
no detector is needed): the embedded reasoner's refinement and text-only layout times per scene,
and the same exchange through the openai backend against the served reasoner over HTTP. Prints
medians and the ratios to the 50 ms budget and to the embedded call, measured in one run.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Sequence

import numpy as np

from lvdiffusor.config import load_params, to_dict
from lvdiffusor.domains import load_domain

BUDGET_S = 0.05


def _times(fn, items) -> list[float]:
    out = []
    for item in items:
        t0 = time.perf_counter()
        fn(item)
        out.append(time.perf_counter() - t0)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="lvd bench llm", description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=40, help="scenes per domain (default 40)")
    parser.add_argument("--domain", action="append", help="a domain (repeatable; default: all four)")
    parser.add_argument("--params", default=None, help="params file (default: params.yaml)")
    parser.add_argument("--no-http", action="store_true", help="skip the HTTP round trip")
    args = parser.parse_args(argv)

    from lvdiffusor.llm import Refiner, RulesBackend, RulesConfig, load_llm_config
    from lvdiffusor.llm.batch import text_only_objects
    from lvdiffusor.llm.client import OpenAIBackend
    from lvdiffusor.llm.server import serve
    from lvdiffusor.prompting import make_prompts
    from lvdiffusor.scene import Scene
    from lvdiffusor.vlm import make_vlm

    params = load_params(args.params)
    names = args.domain or list(params.domain_names)
    domains = [load_domain(params, n) for n in names]
    llm = load_llm_config(params.llm)
    # The embedded reasoner at the params' sampling settings (llm=rules), else the template.
    temperature, seed = (llm.temperature, llm.seed) if isinstance(llm, RulesConfig) else (0.0, 0)
    server = None if args.no_http else serve(domains, port=0)
    print(f"{'domain':<18} {'scenes':>6} {'refine ms':>10} {'x budget':>9} "
          f"{'text-only ms':>13} {'http ms':>8} {'http/embedded':>14}")
    try:
        for domain in domains:
            prompts = make_prompts(domain, int(params.seed)).head(args.scenes)
            images = make_vlm(to_dict(params.vlm), domain).generate(list(prompts["prompt"]), [int(s) for s in prompts["seed"]])
            scenes = [Scene(r.scene_id, im.truth or []) for r, im in zip(prompts.itertuples(), images) if im.truth]
            lists = [text_only_objects(json.loads(r.requested), domain, int(r.seed)) for r in prompts.itertuples()]
            embedded = Refiner(RulesBackend([domain], temperature=temperature, seed=seed), domain)
            embedded.refine(scenes[0])  # warm-up: imports, first optimiser call
            refine = float(np.median(_times(embedded.refine, scenes)))
            text = float(np.median(_times(lambda objs: embedded.layout_from_objects("t", objs), lists)))
            http = "n/a"
            ratio = "n/a"
            if server is not None:
                remote = Refiner(OpenAIBackend({"base_url": server.base_url, "model": "lvd-rules", "api_key_env": None,
                                                "max_retries": 0, "timeout": 30.0}), domain)
                remote.refine(scenes[0])
                t_http = float(np.median(_times(remote.refine, scenes)))
                http, ratio = f"{1000 * t_http:.1f}", f"{t_http / refine:.2f}"
            print(f"{domain.name:<18} {len(scenes):>6} {1000 * refine:>10.1f} {refine / BUDGET_S:>9.2f} "
                  f"{1000 * text:>13.1f} {http:>8} {ratio:>14}")
    finally:
        if server is not None:
            server.shutdown()
            server.server_close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
