"""The methods the paper compares, behind one interface: K goal layouts per test configuration.

Ours, Ours w/o LLM and Ours w/o VLM are the diffusion models trained on the full, no_llm and
no_vlm datasets, sampled with params `sampler` (collision guidance, temperature and prior included);
Ours (unguided) is the full model sampled without guidance, and Ours (temperature 1, iid) the full
model at its own distribution with independent prior draws (made only where params' sampler
differs from that). Rand-No-Coll and DALL-E-Bot-style are the paper's baselines, in
lvdiffusor.evaluation.model_free with the methods' interface (MethodResult, GoalMethod) and
`make_baselines` (MODEL_FREE, drawn by stage `baselines`); Lookup (lvdiffusor.evaluation.lookup)
copies the nearest training layouts. lvdiffusor.evaluation.lineup.make_methods builds them all.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from lvdiffusor.evaluation.lookup import Lookup
from lvdiffusor.evaluation.metrics import as_poses
from lvdiffusor.evaluation.model_free import MethodResult, configuration, scene_rng
from lvdiffusor.names import FULL, NO_LLM, NO_VLM
from lvdiffusor.scene import Scene

# method key -> (dataset variant of its model, what it changes of params `sampler`, by
# sampler_config.merge_sampler: None drops a key, a dict changes those keys of that block);
# ours_t1 is the model's own distribution with K independent draws, so it has no repulsion
# between them either
DIFFUSION_METHODS: dict[str, tuple[str, dict]] = {
    "ours": (FULL, {}),
    "ours_unguided": (FULL, {"guidance": None}),
    "ours_t1": (FULL, {"temperature": 1.0, "prior": "iid", "repulsion": {"weight": 0.0}}),
    "ours_no_llm": (NO_LLM, {}),
    "ours_no_vlm": (NO_VLM, {}),
}


class DiffusionMethod:
    """Ours (or an ablation): goals sampled from a trained score model."""

    def __init__(self, key: str, model: Any, solver: str, solver_cfg: Mapping | None, draw_goals: Callable):
        """`draw_goals` is lvdiffusor.diffusion.draw_goals (given, so that this module imports no torch)."""
        self.key = key
        self.model = model
        self.solver = solver
        self.solver_cfg = dict(solver_cfg or {})
        self._draw_goals = draw_goals

    def generate(self, scenes: Sequence[Scene], num_samples: int, seed: int) -> MethodResult:
        """Returns the model's K goals per scene as poses: its own yaw where the model has an
        orientation, else the configuration's (0)."""
        start = time.perf_counter()
        goals = self._draw_goals(
            self.model, [configuration(s) for s in scenes], num_samples,
            solver=self.solver, solver_cfg=self.solver_cfg, seed=seed,
        )
        return MethodResult([as_poses(xy, yaw) for xy, yaw in zip(goals.positions, goals.yaws)],
                            time.perf_counter() - start)


# The rows of one model for many functions (issue 32): the joint model of every domain, sampled under
# the domain's function; the one trained without the domain (a function it never saw); and a hand-made
# reference for it, the model of the domain's mirror (the same scenario, the other hand) mirrored in x.
JOINT_METHOD, COMPOSED_METHOD, MIRRORED_METHOD = "ours_joint", "ours_composed", "mirrored"


class MirroredMethod:
    """A hand-made prior: another domain's model's goals mirrored in x (x -> -x, a heading theta ->
    pi - theta, folded to each object's symmetry). A right-handed layout mirrored is a left-handed one
    wherever handedness is the only difference; that is the assumption, said as such in the report."""

    key = MIRRORED_METHOD

    def __init__(self, inner: DiffusionMethod, symmetries: Sequence[str] | Callable[[Scene], Sequence[str]]):
        self.inner = inner
        self.symmetries = symmetries

    def generate(self, scenes: Sequence[Scene], num_samples: int, seed: int) -> MethodResult:
        from lvdiffusor.geometry import fold_yaw

        result = self.inner.generate(scenes, num_samples, seed)
        goals = []
        for scene, g in zip(scenes, result.goals):
            sym = self.symmetries(scene)
            out = np.array(g, dtype=np.float64, copy=True)
            out[..., 0] = -out[..., 0]
            out[..., 2] = np.stack([fold_yaw(np.pi - out[..., i, 2], sym[i]) for i in range(out.shape[-2])], axis=-1)
            goals.append(out)
        return MethodResult(goals, result.seconds, dict(result.extras))


class LookupMethod:
    """Lookup: the K nearest distinct training layouts of the `full` dataset per scene.

    Its extras say how far the diversification reached: `scenes_fewer_distinct`, the scenes whose
    training table gave fewer than K distinct goals (they repeat there), `distinct_goals_mean`, the
    distinct goals per scene, and `goals_other_objects`, the goals copied from a layout of other
    objects than the test's because those with the same objects gave fewer than K distinct ones.
    """

    key = "lookup"

    def __init__(self, lookup: Lookup):
        self.lookup = lookup

    def generate(self, scenes: Sequence[Scene], num_samples: int, seed: int) -> MethodResult:
        start = time.perf_counter()
        drawn = [self.lookup.draw(configuration(s), num_samples, scene_rng(seed, i)) for i, s in enumerate(scenes)]
        extras = {
            "scenes_fewer_distinct": float(sum(d.distinct < num_samples for d in drawn)),
            "distinct_goals_mean": float(np.mean([d.distinct for d in drawn])),
            "goals_other_objects": float(sum(d.other_objects for d in drawn)),
        }
        return MethodResult([d.goals for d in drawn], time.perf_counter() - start, extras)
