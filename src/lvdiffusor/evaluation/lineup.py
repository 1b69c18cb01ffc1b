"""The line-up of the comparison: every method of LABELS built from params.yaml, the models included.

Kept apart from lvdiffusor.evaluation.methods and .model_free, which need no model: stage
`baselines` imports the model-free baselines from .model_free, without the diffusion package, so
that an edit to sampling or to the line-up does not rerun it (a stage's code is its script's
import closure, lvdiffusor.closure).
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping, Sequence
from typing import Any

from lvdiffusor.domains import Domain
from lvdiffusor.evaluation.lookup import Lookup
from lvdiffusor.evaluation.methods import (
    COMPOSED_METHOD,
    DIFFUSION_METHODS,
    JOINT_METHOD,
    DiffusionMethod,
    LookupMethod,
    MirroredMethod,
)
from lvdiffusor.evaluation.metrics import MetricError
from lvdiffusor.evaluation.model_free import GoalMethod
from lvdiffusor.names import MODEL_FREE
from lvdiffusor.scene import Scene


def make_methods(params: Mapping, domain: Domain, model_path: Callable[[str], Any],
                 train_scenes: Sequence[Scene], baselines: Mapping[str, GoalMethod],
                 variants: Collection[str] | None = None,
                 joint: Mapping[str, Any] | None = None) -> list[GoalMethod]:
    """Returns every method of the comparison (LABELS' order), built from params.yaml.

    `variants` restricts the diffusion methods to those whose model is of one of these dataset
    variants (default: all of them); stage `evaluate` passes the variants trained with its seed.
    `model_path(variant)` gives the checkpoint of a dataset variant; `train_scenes` are the
    `full` dataset's training layouts (Lookup's table). The sampler is params `sampler`: its
    name, and the rest as the solver's settings, changed as DIFFUSION_METHODS says (ours_unguided
    without the guidance, ours_t1 at temperature 1 with iid prior draws and no repulsion, made
    only where that changes the sampler).
    `baselines` gives the MODEL_FREE methods by key: as stage `baselines` drew them (StoredMethod),
    or built to draw here (lvdiffusor.jobs.baselines.build_baselines).
    `joint` gives the model files of the rows of one model for many functions (joint_rows): ours_joint
    and ours_composed, sampled under the domain's function with the same sampler as ours, and
    mirrored (the mirror domain's `full` model, its goals mirrored in x).
    """
    from lvdiffusor.diffusion import draw_goals, load_model
    from lvdiffusor.diffusion.sampler_config import load_sampler_config, merge_sampler
    from lvdiffusor.evaluation.config import load_eval_config

    sampler = load_sampler_config(params["sampler"]).model_dump()
    solver = sampler.pop("name")
    ev = load_eval_config(params["eval"])
    wanted = {}
    for key, (variant, change) in DIFFUSION_METHODS.items():
        cfg = {k: v for k, v in merge_sampler(sampler, change).items() if v is not None}
        if (variants is None or variant in variants) and (not change or cfg != sampler):
            wanted[key] = (variant, cfg)  # a variation that changes nothing would be a copy of its row
    models = {variant: load_model(model_path(variant)) for variant in dict.fromkeys(v for v, _ in wanted.values())}
    methods: list[GoalMethod] = [
        DiffusionMethod(key, models[variant], solver, cfg, draw_goals) for key, (variant, cfg) in wanted.items()
    ]
    for key, path in (joint or {}).items():
        if key in (JOINT_METHOD, COMPOSED_METHOD):
            methods.append(DiffusionMethod(key, load_model(path).for_domain(domain), solver, sampler, draw_goals))
        else:
            inner = DiffusionMethod(key, load_model(path), solver, sampler, draw_goals)
            methods.append(MirroredMethod(inner, lambda scene: [domain.symmetry(c) for c in scene.categories]))
    missing = [k for k in MODEL_FREE if k not in baselines]
    if missing:
        raise MetricError(f"the stored baselines lack {missing}; rerun stage baselines (dvc repro)")
    free = dict(baselines)
    # Lookup's fallback draws as many tries per object as Rand-No-Coll (eval.rand_no_coll.max_tries)
    methods += [LookupMethod(Lookup(domain, train_scenes, tries=ev.rand_no_coll.max_tries))]
    return methods + [free[k] for k in MODEL_FREE]


def joint_rows(params: Mapping, domain: Domain, root: Any, seed: int) -> dict[str, Any]:
    """Returns the model files of the rows of one model for many functions on `domain`'s test sets:
    ours_joint (models/joint/all/), and for a domain of params joint.held_out, ours_composed (the
    joint model trained without it) and mirrored (its joint.mirror domain's `full` model), each
    where stage `joint` trains it (its domain runs, and with this seed: joint.held_out_seeds)."""
    from lvdiffusor.config import to_dict
    from lvdiffusor.diffusion.joint import ALL, JointConfig, joint_models, joint_seeds, without
    from lvdiffusor.evaluation.methods import MIRRORED_METHOD
    from lvdiffusor.names import FULL
    from lvdiffusor.paths import JointPaths, Paths

    models = joint_models(params)
    cfg = JointConfig.from_mapping(to_dict(params["joint"]))
    rows = {JOINT_METHOD: JointPaths(root).model(ALL, seed)}
    if without(domain.name) in models and seed in joint_seeds(params, without(domain.name)):
        rows[COMPOSED_METHOD] = JointPaths(root).model(without(domain.name), seed)
        mirror = cfg.mirror.get(domain.name)
        if mirror is not None and mirror in models[ALL]:
            rows[MIRRORED_METHOD] = Paths(root, mirror).model(FULL, seed)
    return rows
