"""The goal methods' common interface and the baselines that need no model, DALL-E-Bot-style and
Rand-No-Coll: what stage `baselines` runs. Their home is apart from the models' methods
(lvdiffusor.evaluation.methods), so that a change there (a report row, a label, the sampler's
use) leaves stage `baselines` and its images and detections as they are. A method is given the
test configuration only (`configuration`: categories and sizes, poses removed: centres and yaws),
so no method can see the ground truth it is scored against. A method's goals are poses (x, y, yaw):
Rand-No-Coll draws its yaws, DALL-E-Bot-style takes the detector's.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, field, replace
from typing import Callable, Mapping, Protocol, Sequence

import numpy as np
from tqdm import tqdm

from lvdiffusor.domains import Domain
from lvdiffusor.evaluation.baselines import DalleBot, Detector, ImageGenerator, RandNoColl
from lvdiffusor.scene import Scene


@dataclass
class MethodResult:
    """The goals one method gave for every test scene, and what it cost."""

    goals: list[np.ndarray]  # per scene, K x N_i x 3 poses: centres in metres and yaws in radians
    seconds: float  # wall time spent generating all goals
    extras: dict[str, float] = field(default_factory=dict)  # method-specific counters

    @property
    def num_goals(self) -> int:
        return sum(len(g) for g in self.goals)


class GoalMethod(Protocol):
    key: str

    def generate(self, scenes: Sequence[Scene], num_samples: int, seed: int) -> MethodResult: ...


def configuration(scene: Scene) -> Scene:
    """Returns the scene with every pose removed, centre and yaw (0): what a method is conditioned on."""
    return Scene(scene.id, [replace(o, x=math.nan, y=math.nan, yaw=0.0) for o in scene.objects], dict(scene.meta))


def scene_rng(seed: int, index: int) -> np.random.Generator:
    """Returns the generator of test scene `index`: independent of the order scenes run in."""
    return np.random.default_rng([int(seed), int(index)])


class RandNoCollMethod:
    """Rand-No-Coll: K independent random collision-free layouts per scene."""

    key = "rand_no_coll"

    def __init__(self, placer: RandNoColl):
        self.placer = placer

    def generate(self, scenes: Sequence[Scene], num_samples: int, seed: int) -> MethodResult:
        start = time.perf_counter()
        goals = [
            self.placer.goals(configuration(s), num_samples, scene_rng(seed, i))
            for i, s in enumerate(tqdm(scenes, desc="rand_no_coll", disable=None, leave=False))
        ]
        return MethodResult(goals, time.perf_counter() - start)


class DalleBotMethod:
    """DALL-E-Bot-style: K goals per scene, each from at most max_attempts VLM images."""

    key = "dallebot"

    def __init__(self, bot: DalleBot, workers: int = 1):
        self.bot = bot
        self.workers = max(1, int(workers))

    def generate(self, scenes: Sequence[Scene], num_samples: int, seed: int) -> MethodResult:
        """Returns K goals per scene. Goal k of scene i is seeded by (seed, i, k) alone, so the
        goals are the same with any number of worker processes."""
        start = time.perf_counter()
        tasks = [(configuration(scene), int(np.random.SeedSequence([int(seed), i, k]).generate_state(1)[0]))
                 for i, scene in enumerate(scenes) for k in range(num_samples)]
        bar = tqdm(total=len(tasks), desc="dallebot", disable=None, leave=False)
        results = []
        from lvdiffusor.workers import resolve_workers

        workers = resolve_workers(self.workers, len(tasks))  # 1 inside a worker process of stage baselines
        if workers == 1 or len(tasks) < 2 * workers:
            for config, goal_seed in tasks:
                results.append(self.bot.goal(config, goal_seed))
                bar.update()
        else:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            # spawn, not fork: the parent has run torch, whose OpenMP pool a forked child must not inherit
            with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                     initializer=_init_worker, initargs=(self.bot,)) as pool:
                for r in pool.map(_worker_goal, tasks, chunksize=max(1, len(tasks) // (8 * workers))):
                    results.append(r)
                    bar.update()
        bar.close()
        goals = [np.stack([poses for poses, _ in results[i * num_samples:(i + 1) * num_samples]])
                 for i in range(len(scenes))]
        records = [rec for _, rec in results]
        reasons = Counter(r.split(" ")[0] for rec in records for r in rec.reasons)
        extras = {
            "attempts_mean": float(np.mean([r.attempts for r in records])),
            "attempts_total": float(sum(r.attempts for r in records)),
            "failures": float(sum(not r.success for r in records)),
            "failure_rate": float(np.mean([not r.success for r in records])),
            **{f"rejected_{k}": float(v) for k, v in sorted(reasons.items())},
        }
        return MethodResult(goals, time.perf_counter() - start, extras)


_BOT: DalleBot | None = None  # a worker process's copy of the baseline


def _init_worker(bot: DalleBot) -> None:
    global _BOT
    _BOT = bot


def _worker_goal(task: tuple[Scene, int]):
    assert _BOT is not None
    return _BOT.goal(*task)


@dataclass(frozen=True)
class DalleBotPrompt:
    """The prompt builder of the baseline: the paper's template for the test objects.

    The adjective is drawn from a generator seeded by the scene id, so a scene's prompt is the
    same in every run and for every attempt (only the image seed changes between attempts).
    """

    domain: Domain

    def __call__(self, scene: Scene) -> str:
        import zlib

        from lvdiffusor.prompting import build_prompt

        counts = dict(Counter(scene.categories))
        return build_prompt(counts, self.domain, np.random.default_rng(zlib.crc32(scene.id.encode())))


def dallebot_prompt(domain: Domain) -> Callable[[Scene], str]:
    """Returns the baseline's prompt builder for `domain` (DalleBotPrompt)."""
    return DalleBotPrompt(domain)




def make_baselines(params: Mapping, domain: Domain, vlm: ImageGenerator, detector: Detector) -> list[GoalMethod]:
    """Returns the model-free baselines (MODEL_FREE's order): DALL-E-Bot-style over the `vlm` and
    `detector` given (the caller builds the backends; this module imports neither), and
    Rand-No-Coll, both set up by params `eval`."""
    from lvdiffusor.evaluation.config import load_eval_config

    ev = load_eval_config(params["eval"])
    placer = RandNoColl(domain, **ev.rand_no_coll.model_dump())
    bot = DalleBot(vlm, detector, domain, dallebot_prompt(domain), fallback=placer, max_attempts=ev.dallebot.max_attempts)
    return [DalleBotMethod(bot, workers=ev.workers), RandNoCollMethod(placer)]
