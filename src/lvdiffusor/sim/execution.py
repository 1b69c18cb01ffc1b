"""Executing a set of scenes: initial arrangements, goal checks, episodes and their images."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
from tqdm import tqdm

from lvdiffusor.domains import Domain
from lvdiffusor.io import write_bytes
from lvdiffusor.scene import Scene
from lvdiffusor.sim.arrange import initial_arrangement
from lvdiffusor.sim.config import SimConfig
from lvdiffusor.sim.episode import GoalError, InitialPoseError, check_goals, check_initial, run_episode
from lvdiffusor.sim.metrics import EpisodeResult
from lvdiffusor.sim.render import gif_bytes


@dataclass
class Execution:
    """The episodes of a scene set, and the scenes rejected before execution (id -> why)."""

    results: list[EpisodeResult] = field(default_factory=list)
    rejected: dict[str, str] = field(default_factory=dict)


def prepare(scenes: Sequence[Scene], goals: Sequence[np.ndarray], domain: Domain, cfg: SimConfig,
            seed: int) -> tuple[list[tuple[Scene, np.ndarray]], dict[str, str]]:
    """Returns the (initial scene, goal) pairs that can run, and the rejected ones with why."""
    ready, rejected = [], {}
    for k, (scene, goal) in enumerate(zip(scenes, goals)):
        try:
            initial = initial_arrangement(scene, domain, cfg.arrangement, (seed, k))
            check_initial(domain, initial)
            ready.append((initial, check_goals(domain, initial, goal)))
        except (GoalError, InitialPoseError) as err:
            rejected[scene.id] = str(err)
    return ready, rejected


def execute(ready: Sequence[tuple[Scene, np.ndarray]], domain: Domain, cfg: SimConfig, seed: int, *,
            images: bool = False, gif_scene: int | None = None, gui: bool = False) -> list[EpisodeResult]:
    """Returns one EpisodeResult per prepared scene, in order, with a progress bar."""
    results = []
    for k, (initial, goal) in enumerate(tqdm(ready, desc=f"execute {domain.name}", unit="scene", disable=None)):
        results.append(run_episode(domain, initial, goal, cfg, seed, images=images, gif=(k == gif_scene), gui=gui))
    return results


def write_images(results: Sequence[EpisodeResult], folder: Path, frame_seconds: float) -> list[Path]:
    """Writes <scene>_before.png / <scene>_after.png and episode.gif; returns the paths."""
    import io

    written = []
    for r in results:
        for name, img in (("before", r.before), ("after", r.after)):
            if img is None:
                continue
            buf = io.BytesIO()
            img.save(buf, format="PNG")
            path = folder / f"{r.scene_id}_{name}.png"
            write_bytes(path, buf.getvalue())
            written.append(path)
        if r.frames:
            path = folder / "episode.gif"
            write_bytes(path, gif_bytes(r.frames, frame_seconds))
            written.append(path)
    return written
