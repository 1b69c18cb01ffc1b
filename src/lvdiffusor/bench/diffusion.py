"""`lvd bench diffusion`: training, solver and forward-pass throughput, measured in one run.

Prints, on this machine and in one run (medians; ratios are what compare across machines):
- the fp32 matmul peak (a large torch matmul) and the score network's forward throughput as a
  fraction of it (FLOPs per forward from the layer shapes, GraphScoreNet.matmul_flops);
- training throughput in scenes/s at the default batch size (the real training loop);
- per solver, unguided and with params.yaml's collision guidance: layouts/s for a batch of 1,000
  scenes of 6 to 8 objects, or of each batch size of `--scenes 1,300` (the median of `--repeats`
  runs, unguided and guided in turn, and guidance's cost as a ratio to unguided), NFE, and on a
  val split the coverage score (with its ratio to RK45's), the collision rate and functional
  accuracy.

Data: rule-keeping synthetic layouts of the domain (lvdiffusor.diffusion.synthetic), or with
`--model PATH --dataset PATH` a trained model and its dataset's val split.
`--sigma-study 5,10,20,50` also trains one model per sigma_max and compares them;
`--guidance-study --model PATH --dataset PATH` compares guidance settings on a val split.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Sequence

import numpy as np
import torch

from lvdiffusor.bench.timer import median_seconds
from lvdiffusor.config import compose_group, load_params, to_dict
from lvdiffusor.diffusion.goals import CHUNK_SCENES, draw_goals
from lvdiffusor.diffusion.model import GoalModel, load_model
from lvdiffusor.diffusion.pose import symmetries_of
from lvdiffusor.diffusion.sampler_config import SHARED_SAMPLER_KEYS
from lvdiffusor.diffusion.synthetic import synthetic_scene, synthetic_scenes
from lvdiffusor.diffusion.train import TrainResult, train_model
from lvdiffusor.domains import Domain, load_domain
from lvdiffusor.errors import LvdError
from lvdiffusor.functional import is_functional
from lvdiffusor.scene import Scene


def matmul_peak(n: int = 2048, repeats: int = 7) -> float:
    """Returns this machine's fp32 matmul throughput in FLOP/s: the best of `repeats`.

    The best, not the median: a peak is what the machine can do, and on a shared machine the
    median of a 0.1 s kernel drifts with the neighbours' load (it makes the fraction of peak
    look better than it is).
    """
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        a @ b
        times.append(time.perf_counter() - t0)
    return 2 * n**3 / min(times)


def forward_fraction(model: GoalModel, peak: float, scenes: int = CHUNK_SCENES, objects: int = 8,
                     repeats: int = 9) -> tuple[float, float]:
    """Returns (FLOP/s, fraction of `peak`) of the score network's forward on full scenes."""
    g = torch.Generator().manual_seed(0)
    dev = model.device
    x = torch.randn(scenes, objects, model.score_net.dims, generator=g).to(dev)  # the state: 2, or 2 + yaw
    t = torch.rand(scenes, generator=g).to(dev)
    sizes = (torch.rand(scenes, objects, 2, generator=g) * 0.5).to(dev)
    cats = torch.randint(0, len(model.categories), (scenes, objects), generator=g).to(dev)
    mask = torch.ones(scenes, objects, dtype=torch.bool, device=dev)
    net = model.score_net
    with torch.inference_mode():
        net(x, t, sizes, cats, mask)
        sec = median_seconds(lambda: net(x, t, sizes, cats, mask), repeats)
    rate = net.matmul_flops(scenes * objects, scenes) / sec
    return rate, rate / peak


def scenes_with_counts(domain: Domain, n: int, lo: int, hi: int, seed: int) -> list[Scene]:
    """Returns n synthetic scenes of lo..hi objects (drawn, kept if their count fits)."""
    rng = np.random.default_rng(seed)
    out: list[Scene] = []
    while len(out) < n:
        s = synthetic_scene(domain, rng, f"b{len(out):05d}")
        if lo <= len(s) <= hi:
            out.append(s)
    return out


def train_synthetic(params, domain: Domain, train_scenes, val_scenes, steps: int,
                    model_overrides: dict | None = None) -> TrainResult:
    """Returns a model trained on synthetic scenes for exactly `steps` steps (the EMA weights after the last)."""
    cfg = dict(to_dict(params.train))
    cfg.update(epochs=10**6, steps=steps, patience_steps=0, keep_best=False)
    model_cfg = {**to_dict(params.model), **(model_overrides or {})}
    return train_model(train_scenes, val_scenes, domain=domain.name, categories=domain.categories,
                       workspace=domain.ws, max_objects=domain.max_objects, model_cfg=model_cfg,
                       train_cfg=cfg, seed=int(params.seed), max_steps=steps, stacking=domain.stacking,
                       symmetries=symmetries_of(domain))


def steady_rate(result: TrainResult) -> float:
    """Returns training scenes/s over the rounds after the first (start-up excluded)."""
    h, sec = result.history, result.round_seconds
    if len(h) < 3:
        return result.timing["scenes_per_s"] or float("nan")
    return (h[-1]["step"] - h[0]["step"]) * result.metrics["batch_size"] / (sec[-1] - sec[0])


def pairwise_scale(domain: Domain, scenes: Sequence[Scene]) -> tuple[float, float]:
    """Returns (max, median) Euclidean distance between layouts of the same objects, normalised units.

    Song & Ermon (2020), technique 1: sigma_max should be about the largest such distance.
    """
    half = domain.ws.half_extent
    groups: dict[tuple, list[np.ndarray]] = {}
    for s in scenes:
        order = sorted(range(len(s)), key=lambda i: (s.objects[i].category, i))
        key = tuple(s.objects[i].category for i in order)
        groups.setdefault(key, []).append((s.positions()[order] / half).ravel())
    dmax, meds = 0.0, []
    for vecs in groups.values():
        if len(vecs) < 2:
            continue
        v = np.stack(vecs)
        d = np.sqrt(((v[:, None] - v[None]) ** 2).sum(-1))[np.triu_indices(len(v), 1)]
        dmax = max(dmax, float(d.max()))
        meds.append(float(np.median(d)))
    return dmax, float(np.median(meds)) if meds else float("nan")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="lvd bench diffusion", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--domain", default="dinner_vanilla")
    parser.add_argument("--train-steps", type=int, default=3000,
                        help="train the bench and study models for exactly this many steps")
    parser.add_argument("--skip-bench", action="store_true", help="only the sigma_max study")
    parser.add_argument("--scenes", default="1000",
                        help="scenes of 6-8 objects for solver throughput; comma-separated (e.g. 1,300) for several batch "
                             "sizes in one run")
    parser.add_argument("--val", type=int, default=60, help="val scenes for the coverage score")
    parser.add_argument("--k", type=int, default=10, help="samples per val scene for the coverage score")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per solver setting (the median is printed)")
    parser.add_argument("--solvers", default="rk45,euler,heun,dpm2",
                        help="comma-separated NAME or NAME:STEPS, e.g. rk45,heun:12")
    parser.add_argument("--model", default=None, help="a trained model file instead of training one")
    parser.add_argument("--dataset", default=None, help="with --model: dataset parquet whose val split to score")
    parser.add_argument("--sigma-study", default=None, metavar="S1,S2,..",
                        help="also train one model per sigma_max and compare coverage and rule keeping")
    parser.add_argument("--guidance-study", action="store_true",
                        help="with --model and --dataset: compare guidance settings on the val split")
    parser.add_argument("--guidance-profile", action="store_true",
                        help="with --model: where guided sampling's extra time goes, per --scenes batch size: the "
                             "network's calls alone, the guidance alone, and the two interleaved as the solver runs them")
    parser.add_argument("--plateau", action="store_true",
                        help="also train with params.yaml's train config as is (as stage train does) and print the curve")
    parser.add_argument("--seed", type=int, default=None, help="override params.yaml seed (data, training, sampling)")
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    args = parser.parse_args(argv)
    args.scenes = _counts(args.scenes)  # a bad list fails here, before anything is measured
    if args.threads:
        torch.set_num_threads(args.threads)
    params = load_params()
    if args.seed is not None:
        params.seed = args.seed
    domain = load_domain(params, args.domain)
    print(f"lvd bench diffusion: domain {domain.name}, torch {torch.__version__}, "
          f"{torch.get_num_threads()} threads, device {'cuda' if torch.cuda.is_available() else 'cpu'}, seed {params.seed}")
    seed = int(params.seed)
    train_scenes = synthetic_scenes(domain, domain.sizes.train, seed, "train")
    val = synthetic_scenes(domain, args.val, seed + 1, "val")
    if args.guidance_study:
        if not (args.model and args.dataset):
            raise LvdError("--guidance-study needs --model and --dataset (a trained model and its val split)")
        from lvdiffusor.jobs.train import read_splits

        guidance_study(args, params, domain, load_model(args.model), read_splits(args.dataset, domain)[1])
        return 0
    if args.guidance_profile:
        if not args.model:
            raise LvdError("--guidance-profile needs --model (a trained model)")
        guidance_profile(args, params, domain, load_model(args.model))
        return 0
    if not args.skip_bench:
        throughput(args, params, domain, train_scenes, val)
    if args.plateau:
        plateau(params, domain, train_scenes, synthetic_scenes(domain, domain.sizes.val, seed + 1, "val"))
    if args.sigma_study:
        sigma_study(args, params, domain, train_scenes, val, [float(v) for v in args.sigma_study.split(",")])
    return 0


def throughput(args, params, domain: Domain, train_scenes, val) -> None:
    """Prints matmul peak, training scenes/s, forward fraction of peak, and per-solver figures."""
    seed, bs = int(params.seed), int(params.train.batch_size)
    peak = matmul_peak()
    print(f"matmul peak (fp32, 2048^3, best of 7): {peak / 1e9:.1f} GFLOP/s")
    if args.model:
        model = load_model(args.model)
        if args.dataset:
            from lvdiffusor.jobs.train import read_splits

            _, val = read_splits(args.dataset, domain)
    else:
        threads = torch.get_num_threads()
        result = train_synthetic(params, domain, train_scenes, val, args.train_steps)
        model = result.model
        print(f"training: {steady_rate(result):.0f} scenes/s at batch {bs} "
              f"({torch.get_num_threads()} threads, train.num_threads={params.train.num_threads}; "
              f"{result.metrics['steps']} steps in {result.seconds:.0f} s, "
              f"{len(train_scenes)} synthetic scenes, val loss {result.metrics['val_loss']:.3f})")
        torch.set_num_threads(threads)  # sampling uses every thread again
    params_n = sum(p.numel() for p in model.score_net.parameters())
    peak = max(peak, matmul_peak())  # again, next to the forward, at the same load
    rate, frac = forward_fraction(model, peak)
    print(f"forward: {rate / 1e9:.1f} GFLOP/s (median of 9) = {100 * frac:.0f}% of matmul peak {peak / 1e9:.1f} GFLOP/s "
          f"({params_n} parameters, {CHUNK_SCENES} scenes x 8 objects per call, "
          f"{model.score_net.matmul_flops(8, 1) / 1e6:.2f} MFLOP per scene)")

    counts = args.scenes
    bench_sets = {n: scenes_with_counts(domain, n, 6, 8, seed + 2) for n in counts}
    guidance = to_dict(params.sampler).get("guidance")
    rows = []
    for spec in args.solvers.split(","):
        # NAME (params.yaml's options if it is the configured sampler, else conf/sampler/NAME.yaml's)
        # or NAME:STEPS; each unguided and with params.yaml's guidance
        name, _, steps = spec.partition(":")
        # (another solver keeps what every solver shares, so that the coverage columns compare
        # solvers, not temperatures; the guidance is set per row below)
        sampler = to_dict(params.sampler)
        base = sampler if params.sampler.name == name else {
            **compose_group("sampler", name), **{k: sampler[k] for k in SHARED_SAMPLER_KEYS if k in sampler}}
        base = {k: v for k, v in base.items() if k not in ("name", "guidance")}
        if steps:
            base["steps"] = int(steps)
        runs = {(n, guided): [] for n in counts for guided in (False, True)}
        for _ in range(args.repeats):  # unguided and guided in turn, each batch size, so that all see the same load
            for n in counts:
                for guided in (False, True):
                    options = {**base, **({"guidance": guidance} if guided else {})}
                    t0 = time.perf_counter()
                    goals = draw_goals(model, bench_sets[n], 1, name, options, seed)
                    runs[n, guided].append((time.perf_counter() - t0, goals.nfe))
        scores = {guided: val_scores(model, val, domain, args.k, name, {**base, **({"guidance": guidance} if guided else {})},
                                     seed) for guided in (False, True)}
        for n in counts:
            for guided in (False, True):
                sec = statistics.median(t for t, _ in runs[n, guided])
                rows.append((n, spec, guided, runs[n, guided][0][1], n / sec, *scores[guided]))
    for n in counts:
        block = [r[1:] for r in rows if r[0] == n]
        ref = next((r for r in block if r[0] == "rk45" and not r[1]), block[0])
        print(f"solvers ({n} scenes of 6-8 objects, 1 sample each, median of {args.repeats} runs; "
              "coverage, collision and functional "
              f"accuracy: {len(val)} val scenes, K={args.k}; guidance: params.yaml's sampler.guidance):")
        for (spec, guided, nfe, lps, cs, coll, func), prev in zip(block, [None] + block[:-1]):
            cost = f", {prev[3] / lps:.2f}x the unguided time" if guided and prev is not None and prev[0] == spec else ""
            print(f"  {spec:8s} {'guided  ' if guided else 'unguided'} NFE {nfe:4d} ({ref[2] / nfe:5.1f}x fewer than {ref[0]})  "
                  f"{lps:8.0f} layouts/s{cost}  coverage {cs:.4f} m^2 ({100 * (cs / ref[4] - 1):+.1f}% vs {ref[0]})  "
                  f"collision {coll:.3f}  functional {func:.3f}")


def _synchronize(device) -> None:
    """Waits for the device's queued work, so that a GPU's time is the work's, not its launch's."""
    if torch.device(device).type == "cuda":
        torch.cuda.synchronize(device)


def _counts(text: str) -> list[int]:
    """Returns --scenes' batch sizes: positive integers, comma-separated."""
    try:
        counts = [int(c) for c in str(text).split(",")]
    except ValueError:
        counts = []
    if not counts or min(counts) < 1:
        raise LvdError(f"--scenes: expected positive counts, comma-separated (e.g. 1,300), got {text!r}")
    return counts


def guidance_profile(args, params, domain: Domain, model: GoalModel) -> None:
    """Prints, per --scenes batch size, where guided sampling's extra time goes. One guided solve
    (params.yaml's sampler, 1 goal a scene, the prior drawn iid) records each call's state, time and
    network score; then, medians of --repeats rounds in one run: the network's calls alone, the
    guidance's work alone (the same calls, each on its recorded score; the batch's constants, made
    once per solve, are not in it), and the two interleaved as the solver interleaves them. Where
    the third exceeds the sum of the first two, that excess is guidance's cost too, and no cheaper
    push removes it; the run measures it, not its cause (caches that each workload evicts for the
    other, threads that wake up, are the likely ones)."""
    from lvdiffusor.diffusion.goals import score_function, torch_threads
    from lvdiffusor.diffusion.guidance import CollisionGuidance, guided_score, stacking_matrix, support_matrix
    from lvdiffusor.diffusion.sampler_config import load_draw_config
    from lvdiffusor.diffusion.samplers import get_solver

    sampler = to_dict(params.sampler)
    name = sampler.pop("name")
    cfg = load_draw_config(name, sampler)
    if cfg.guidance is None:
        raise LvdError("params.yaml's sampler.guidance is off (weight 0): nothing to profile")
    seed = int(params.seed)
    print(f"guidance profile: {name}, 1 goal a scene, median of {args.repeats} rounds")
    for n in args.scenes:
        batch = model.encode(scenes_with_counts(domain, n, 6, 8, seed + 2))
        net = score_function(model, batch)
        guide = CollisionGuidance(cfg.guidance, batch, model.half_extent, stacking_matrix(model.categories, model.stacking),
                                  support_matrix(model.categories, model.stacking))
        calls = []

        def recording(x, t):
            out = net(x, t)
            calls.append((x.clone(), t.clone(), out.clone()))
            return out

        gen = torch.Generator(device=model.device).manual_seed(seed)
        x = model.sde.prior_sampling(tuple(batch.x.shape), generator=gen, device=model.device)
        x = x * (batch.state_mask() * cfg.temperature)
        recorded = {}
        guided = guided_score(lambda x, t: recorded["score"], model.sde, guide, None)

        def nets():
            for x, t, _ in calls:
                net(x, t)

        def guidance():
            for x, t, out in calls:
                recorded["score"] = out
                guided(x, t)

        def both():
            for x, t, out in calls:
                net(x, t)
                recorded["score"] = out
                guided(x, t)

        with torch_threads(cfg.num_threads):
            get_solver(name)(guided_score(recording, model.sde, guide, None), x, model.sde, model.eps, disable=True,
                             **cfg.solver_options())
            times = {}
            for _ in range(args.repeats):  # in turn, so that all three see the same load
                for label, fn in (("network", nets), ("guidance", guidance), ("interleaved", both)):
                    _synchronize(model.device)
                    t0 = time.perf_counter()
                    fn()
                    _synchronize(model.device)
                    times.setdefault(label, []).append(time.perf_counter() - t0)
        med = {k: statistics.median(v) * 1e3 for k, v in times.items()}
        alone = med["network"] + med["guidance"]
        print(f"  {n:5d} scenes, {len(calls)} calls: network alone {med['network']:.2f} ms, guidance alone "
              f"{med['guidance']:.2f} ms ({med['guidance'] / med['network']:.2f}x the network), interleaved "
              f"{med['interleaved']:.2f} ms: {med['interleaved'] / alone:.2f}x the two alone")


def val_scores(model: GoalModel, val: Sequence[Scene], domain: Domain, k: int, solver: str, options: dict,
               seed: int) -> tuple[float, float, float]:
    """Returns (mean coverage, collision rate, functional accuracy) of K goals per val scene, drawn
    for the scenes' configurations (no pose of theirs: centres and yaws removed) and scored as
    poses, the boxes turned to the goals' yaws."""
    from lvdiffusor.evaluation.metrics import as_poses, collision_rate, coverage_score, functional_accuracy
    from lvdiffusor.evaluation.model_free import configuration

    goals = draw_goals(model, [configuration(v) for v in val], k, solver, options, seed)
    layouts = [v.with_poses(as_poses(xy, yaw)) for v, g, y in zip(val, goals.positions, goals.yaws)
               for xy, yaw in zip(g, y)]
    return (float(np.mean([coverage_score(v, g) for v, g in zip(val, goals.positions)])),
            collision_rate(layouts, domain), functional_accuracy(layouts, domain))


GUIDANCE_STUDY = (  # (weight, sigma_start, sigma_full, iterations): the docs/diffusion.md table
    (1.0, 0.3, 0.05, 4), (1.0, 1.0, 0.1, 8), (1.5, 0.5, 0.1, 16), (1.5, 1.0, 0.1, 16), (1.5, 2.0, 0.2, 8),
    (1.5, 2.0, 0.2, 16), (1.5, 2.0, 0.2, 32),
)
ONE_GOAL_SCENES, ONE_GOAL_ROUNDS = 5, 5  # the guidance study's one-goal timing: scenes, and solves of each


def one_goal_cost(model: GoalModel, domain: Domain, name: str, sampler: dict, guidance: dict, seed: int) -> float:
    """Returns guided sampling's time over unguided for one goal (the median over ONE_GOAL_ROUNDS
    rounds of solving ONE_GOAL_SCENES synthetic scenes of 6-8 objects one at a time, guided and
    unguided in turn): the cost a robot waiting for one goal pays, which the study sets beside what
    each setting buys."""
    scenes = scenes_with_counts(domain, ONE_GOAL_SCENES, 6, 8, seed + 2)
    times = {False: [], True: []}
    for _ in range(ONE_GOAL_ROUNDS):
        for guided in (False, True):
            options = {**sampler, **({"guidance": guidance} if guided else {})}
            t0 = time.perf_counter()
            for scene in scenes:
                draw_goals(model, [scene], 1, name, options, seed)
            times[guided].append(time.perf_counter() - t0)
    return statistics.median(times[True]) / statistics.median(times[False])


def guidance_study(args, params, domain: Domain, model: GoalModel, val: Sequence[Scene]) -> None:
    """Prints coverage, collision and functional accuracy of the configured solver unguided and with
    each guidance setting of GUIDANCE_STUDY (and its one-goal time over unguided), where the domain
    stacks objects the configured guidance with its support term off and on, and the configured
    guidance at tolerance 0 (a scene settles only when its step is 0) and at its own, on the same
    val scenes and seed."""
    seed = int(params.seed)
    sampler = to_dict(params.sampler)
    name, base = sampler.pop("name"), sampler.pop("guidance")
    print(f"guidance study: {name}, {len(val)} val scenes, K={args.k}")
    cs, coll, func = val_scores(model, val, domain, args.k, name, sampler, seed)
    print(f"  unguided                                    collision {coll:.3f}  coverage {cs:.4f}  functional {func:.3f}")
    for w, start, full, it in GUIDANCE_STUDY:
        g = {**base, "weight": w, "sigma_start": start, "sigma_full": full, "iterations": it}
        cs, coll, func = val_scores(model, val, domain, args.k, name, {**sampler, "guidance": g}, seed)
        cost = one_goal_cost(model, domain, name, sampler, g, seed)
        print(f"  weight {w}, sigma {start} -> {full}, {it:2d} iterations   collision {coll:.3f}  coverage {cs:.4f}  "
              f"functional {func:.3f}  one goal {cost:.2f}x the unguided time", flush=True)
    if model.stacking:  # the support term matters only where something stands on something
        for support in (False, True):
            cs, coll, func = val_scores(model, val, domain, args.k, name,
                                        {**sampler, "guidance": {**base, "support": support}}, seed)
            label = f"configured, support {'on' if support else 'off'}"
            print(f"  {label:43s} collision {coll:.3f}  coverage {cs:.4f}  functional {func:.3f}", flush=True)
    for tolerance in sorted({0.0, float(base["tolerance"])}):  # a settled scene's step: the bit-exact 0, and the configured one
        cs, coll, func = val_scores(model, val, domain, args.k, name,
                                    {**sampler, "guidance": {**base, "tolerance": tolerance}}, seed)
        label = f"configured, tolerance {tolerance:g} m"
        print(f"  {label:43s} collision {coll:.3f}  coverage {cs:.4f}  functional {func:.3f}", flush=True)


def plateau(params, domain: Domain, train_scenes, val) -> None:
    """Prints the loss curve and stop of a model trained with params.yaml's train config as is."""
    res = train_model(train_scenes, val, domain=domain.name, categories=domain.categories,
                      workspace=domain.ws, max_objects=domain.max_objects, model_cfg=to_dict(params.model),
                      train_cfg=to_dict(params.train), seed=int(params.seed), stacking=domain.stacking,
                      symmetries=symmetries_of(domain))
    m, t = res.metrics, res.timing
    print(f"plateau: {domain.name}, {m['train_scenes']} train / {m['val_scenes']} val synthetic scenes: "
          f"stopped by {m['stopped_by']} after {m['steps']} steps in {t['seconds']:.1f} s "
          f"({t['scenes_per_s']} scenes/s); best val loss {m['val_loss']:.3f} at step {m['best_step']}")
    rows = list(zip(res.history, res.round_seconds))
    shown = rows[:: max(1, len(rows) // 8)]
    for row, sec in shown + ([rows[-1]] if rows and shown[-1] is not rows[-1] else []):
        print(f"  step {row['step']:6d}  {sec:6.1f} s  train {row['train_loss']:.3f}  val {row['val_loss']:.3f}")


def own_distribution(solver: str) -> dict:
    """Returns conf/sampler/SOLVER.yaml's settings for the model's own distribution: temperature 1,
    independent prior draws, no guidance and no repulsion (what a sigma_max study compares)."""
    cfg = {k: v for k, v in compose_group("sampler", solver).items() if k not in ("name", "guidance")}
    return {**cfg, "temperature": 1.0, "prior": "iid", "repulsion": {**cfg["repulsion"], "weight": 0.0}}


def sigma_study(args, params, domain: Domain, train_scenes, val, values: Sequence[float]) -> None:
    """Prints, per sigma_max, the coverage score, rule keeping and RK45 NFE of a model trained with it."""
    seed = int(params.seed)
    dmax, dmed = pairwise_scale(domain, train_scenes)
    print(f"sigma_max study: largest distance between same-object training layouts {dmax:.2f}, "
          f"median {dmed:.2f} (normalised units; Song & Ermon 2020: sigma_max ~ the largest)")
    for s in values:
        res = train_synthetic(params, domain, train_scenes, val, args.train_steps, {"sigma_max": s})
        goals = draw_goals(res.model, val, args.k, "heun", own_distribution("heun"), seed)
        from lvdiffusor.evaluation.metrics import coverage_score

        cs = float(np.mean([coverage_score(v, g) for v, g in zip(val, goals.positions)]))
        ok = np.mean([is_functional(v.with_positions(xy), domain) for v, g in zip(val, goals.positions) for xy in g])
        rk = draw_goals(res.model, val, args.k, "rk45", own_distribution("rk45"), seed)
        cs_rk = float(np.mean([coverage_score(v, g) for v, g in zip(val, rk.positions)]))
        print(f"  sigma_max {s:5.1f}: coverage heun {cs:.4f} / rk45 {cs_rk:.4f} m^2, rules kept {100 * ok:.0f}% (heun), "
              f"RK45 NFE {rk.nfe}, {res.metrics['steps']} steps in {res.seconds:.0f} s", flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
