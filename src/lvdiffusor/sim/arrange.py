"""Initial arrangements for execution: a seeded, cluttered, non-overlapping placement of a
scene's objects, and (for the benchmark) random scenes of a domain's vocabulary.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from lvdiffusor.domains import Domain
from lvdiffusor.geometry import aabb_half_extents, fold_yaw, overlaps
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
    workspace), each keeping cfg.gap from the boxes placed before it as both are turned
    (separating axes); the region grows to the whole workspace when they do not fit. With
    cfg.random_yaw every attempt also draws the object's yaw, uniform and folded by its symmetry
    (a cluttered table's objects lie every way; a plate keeps yaw 0, the same plate), so a long
    box that does not fit turned one way is tried turned another; without it the objects keep the
    scene's yaws.
    """
    ws = domain.ws
    sizes = scene.sizes()
    symmetries = [domain.symmetry(c) for c in scene.categories]
    order = np.argsort(-sizes[:, 0] * sizes[:, 1], kind="stable")
    for region in np.linspace(cfg.region, 1.0, 5):
        xy, yaw = np.zeros((len(scene), 2)), scene.yaws()
        placed: list[int] = []
        for k in order:
            for _ in range(cfg.attempts):
                turn = float(fold_yaw(rng.uniform(-np.pi, np.pi), symmetries[k])) if cfg.random_yaw else yaw[k]
                box = aabb_half_extents(sizes[k], turn)[0]
                half = np.minimum(ws.half_extent * region - box, ws.half_extent - box)
                if np.any(half < 0):
                    continue
                centre = rng.uniform(-half, half)
                if not placed or not overlaps(np.broadcast_to(centre, (len(placed), 2)), sizes[k], turn,
                                              xy[placed], sizes[placed], yaw[placed], eps=-cfg.gap).any():
                    xy[k], yaw[k] = centre, turn
                    placed.append(int(k))
                    break
            else:
                break
        if len(placed) == len(scene):
            return scene.with_poses(np.column_stack([xy, yaw]))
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
