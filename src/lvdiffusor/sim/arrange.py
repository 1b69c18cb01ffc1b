"""Initial arrangements for execution: a seeded, cluttered, non-overlapping placement of a
scene's objects, and (for the benchmark) random scenes of a domain's vocabulary.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from lvdiffusor.domains import Domain
from lvdiffusor.errors import LvdError
from lvdiffusor.scene import Scene, SceneObject
from lvdiffusor.sim.config import ArrangementConfig


class InitialPoseError(LvdError, ValueError):
    """An initial arrangement cannot be built: missing poses, outside the table, or overlapping."""


class ArrangementError(LvdError, ValueError):
    """The objects of a scene do not fit on the workspace without overlapping."""


def cluttered_arrangement(scene: Scene, domain: Domain, cfg: ArrangementConfig, rng: np.random.Generator) -> Scene:
    """Returns the scene with random initial poses packed into the centre of the workspace.

    Objects are placed largest first, uniformly inside a central region (cfg.region of the
    workspace), keeping cfg.gap between boxes (the axis-aligned box around each as turned, so
    that objects with a yaw keep apart too; at yaw 0 its own box); the region grows to the whole
    workspace when they do not fit.
    """
    ws = domain.ws
    sizes = scene.footprints()
    order = np.argsort(-sizes[:, 0] * sizes[:, 1], kind="stable")
    for region in np.linspace(cfg.region, 1.0, 5):
        placed: dict[int, np.ndarray] = {}
        for k in order:
            half = ws.half_extent * region - sizes[k] / 2
            half = np.minimum(half, ws.half_extent - sizes[k] / 2)
            if np.any(half < 0):
                break
            for _ in range(cfg.attempts):
                xy = rng.uniform(-half, half)
                if all(
                    np.any(np.abs(xy - q) >= (sizes[k] + sizes[m]) / 2 + cfg.gap) for m, q in placed.items()
                ):
                    placed[k] = xy
                    break
            else:
                break
        if len(placed) == len(scene):
            return scene.with_positions(np.array([placed[k] for k in range(len(scene))]))
    raise ArrangementError(f"scene {scene.id}: its {len(scene)} objects do not fit on the workspace")


def random_scene(domain: Domain, rng: np.random.Generator, scene_id: str) -> Scene:
    """Returns a scene of the domain's required and optional objects, sizes drawn in range."""
    cats: list[str] = []
    for c, n in domain.required.items():
        cats += [c] * n
    for c, spec in domain.optional.items():
        if rng.random() < spec.p:
            cats += [c] * int(rng.integers(1, spec.max_count + 1))
            companion = domain.companions.get(c)
            if companion and companion not in cats:
                cats.append(companion)
    cats = cats[: domain.max_objects]
    objs = []
    for c in cats:
        v = domain.vocabulary[c]
        objs.append(SceneObject(c, float(rng.uniform(*v.width)), float(rng.uniform(*v.height))))
    return Scene(scene_id, objs)


def initial_arrangement(scene: Scene, domain: Domain, cfg: ArrangementConfig, seed: int | Sequence[int]) -> Scene:
    """Returns the scene itself when every object has a pose, else a cluttered one drawn from `seed`.

    Raises InitialPoseError when only some objects have poses.
    """
    posed = [o.has_pose for o in scene.objects]
    if all(posed):
        return scene
    if any(posed):
        k = posed.index(False)
        raise InitialPoseError(f"scene {scene.id}: object {k} ({scene.objects[k].category}) has no x, y "
                               "while others do; give all initial poses or none")
    seq = [int(seed)] if isinstance(seed, (int, np.integer)) else [int(v) for v in seed]
    return cluttered_arrangement(scene, domain, cfg, np.random.default_rng(seq))
