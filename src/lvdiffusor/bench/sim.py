"""`lvd bench sim`: pybullet rearrangement episodes per minute on this machine.

Each episode is a random scene of the domain's vocabulary, moved from one seeded cluttered
arrangement to another random one, poses both, at random yaws (the goals do not need a trained
model). Prints, per domain,
the median wall time per episode, episodes per minute, the median simulation steps, the
real-time factor (simulated / wall seconds) and the success rate, all from one run.
"""

from __future__ import annotations

import argparse
import time
import zlib

import numpy as np

from lvdiffusor.config import load_params
from lvdiffusor.domains import load_domain
from lvdiffusor.sim.arrange import cluttered_arrangement, random_scene
from lvdiffusor.sim.config import load_sim_config
from lvdiffusor.sim.episode import run_episode


def bench_domain(domain, cfg, episodes: int, seed: int) -> dict:
    """Returns the medians of `episodes` random episodes of one domain."""
    rng = np.random.default_rng([seed, zlib.crc32(domain.name.encode())])  # own scenes per domain
    spread = cfg.arrangement.model_copy(update={"region": 1.0})
    walls, steps, sim, success = [], [], [], []
    for k in range(episodes):
        scene = random_scene(domain, rng, f"bench{k}")
        placed = cluttered_arrangement(scene, domain, spread, rng)
        goal = np.column_stack([placed.positions(), placed.yaws()])  # poses: each object is turned too
        initial = cluttered_arrangement(scene, domain, cfg.arrangement, rng)
        t0 = time.perf_counter()
        r = run_episode(domain, initial, goal, cfg, seed)
        walls.append(time.perf_counter() - t0)
        steps.append(r.steps)
        sim.append(r.sim_time)
        success.append(r.success_rate)
    wall = float(np.median(walls))
    return {
        "median_wall_s": wall,
        "episodes_per_minute": 60.0 / wall,
        "median_steps": float(np.median(steps)),
        "real_time_factor": float(np.median(np.array(sim) / np.array(walls))),
        "success_rate": float(np.mean(success)),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="lvd bench sim", description=__doc__.splitlines()[0])
    ap.add_argument("--domain", action="append", help="domain (repeatable; default: all)")
    ap.add_argument("--episodes", type=int, default=10, help="episodes per domain (default 10)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--params", default=None)
    args = ap.parse_args(argv)
    params = load_params(args.params)
    cfg = load_sim_config(params["sim"])
    names = args.domain or list(params["domain_names"])
    print(f"{'domain':<20} {'median s/episode':>17} {'episodes/min':>13} {'median steps':>13} "
          f"{'real-time x':>12} {'success':>8}")
    for name in names:
        m = bench_domain(load_domain(params, name), cfg, args.episodes, args.seed)
        print(f"{name:<20} {m['median_wall_s']:>17.2f} {m['episodes_per_minute']:>13.1f} "
              f"{m['median_steps']:>13.0f} {m['real_time_factor']:>12.1f} {100 * m['success_rate']:>7.1f}%")
    return 0
