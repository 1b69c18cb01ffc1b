"""The validated `sampler` block of params.yaml (conf/sampler/): the solver's options, the shared
keys (threads, temperature, prior) and the `guidance` and `repulsion` blocks; every key required,
none unknown, so a misspelt key or a bad value is one line naming it. Stage train does not read
this module (lvdiffusor.diffusion.config holds the `model` block), so a sampler change reruns
evaluate and execute only."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar, Literal, Self, get_args

from pydantic import Field, create_model, model_validator

from lvdiffusor.config import StrictBlock, to_dict, validate_block, validate_choice
from lvdiffusor.diffusion.config import DiffusionConfigError
from lvdiffusor.errors import LvdError


class GuidanceConfigError(LvdError, ValueError):
    """The `sampler.guidance` or `sampler.repulsion` block holds an unusable value."""


class _WeightedBlock(StrictBlock):
    """A nested sampler block that a `weight` of 0 switches off (guidance, repulsion)."""

    WHERE: ClassVar[str]  # its key in params.yaml, for the error line
    weight: float

    @classmethod
    def from_mapping(cls, cfg: Mapping[str, Any] | None) -> Self | None:
        """Returns the validated block, or None for no block or weight 0 (the term is left out)."""
        if cfg is None:
            return None
        model = validate_block(cls, cfg, cls.WHERE, GuidanceConfigError)
        return model if model.weight > 0 else None


class GuidanceConfig(_WeightedBlock):
    """The `sampler.guidance` block (conf/sampler/guidance/*.yaml); weight 0 samples unguided
    (lvdiffusor.diffusion.guidance says what each key does)."""

    WHERE = "sampler.guidance"
    weight: float = Field(ge=0.0, le=2.0)
    sigma_start: float = Field(gt=0.0)
    sigma_full: float = Field(gt=0.0)
    iterations: int = Field(ge=1, le=100)
    tolerance: float = Field(ge=0.0, le=0.01)  # metres: a scene whose step is no larger has settled
    clearance: float = Field(ge=0.0, le=0.05)
    inset: float = Field(ge=0.0, le=0.05)
    support: bool  # a stacked object touching its support must stand on it (guidance.py)

    @model_validator(mode="after")
    def _ramp(self) -> GuidanceConfig:
        if self.sigma_full > self.sigma_start:
            raise ValueError(f"sigma_full ({self.sigma_full}) must not exceed sigma_start ({self.sigma_start})")
        return self



class RepulsionConfig(_WeightedBlock):
    """The `sampler.repulsion` block (conf/sampler/_common.yaml): particle guidance between the K goals
    of a scene; weight 0 samples without (lvdiffusor.diffusion.repulsion says what each key does)."""

    WHERE = "sampler.repulsion"
    weight: float = Field(ge=0.0, le=100.0)
    sigma_full: float = Field(gt=0.0)
    sigma_end: float = Field(gt=0.0)

    @model_validator(mode="after")
    def _ramp(self) -> RepulsionConfig:
        if self.sigma_end > self.sigma_full:
            raise ValueError(f"sigma_end ({self.sigma_end}) must not exceed sigma_full ({self.sigma_full})")
        return self



# The largest sampler.temperature (the prior's noise scale, goals.draw_goals); the smallest is > 0.
MAX_TEMPERATURE = 2.0
# sampler.prior: how the K prior draws of one scene relate (goals.orthogonal_prior)
Prior = Literal["iid", "orthogonal"]
PRIORS: tuple[str, ...] = get_args(Prior)


class _Solver(StrictBlock):
    num_threads: int = Field(ge=0, le=1024)
    temperature: float = Field(gt=0, le=MAX_TEMPERATURE)
    prior: Prior  # the K prior draws of a scene: independent, or orthogonal (goals.orthogonal_prior)
    guidance: GuidanceConfig
    repulsion: RepulsionConfig  # between the K goals of a scene (diffusion.repulsion)

    def solver_options(self) -> dict[str, Any]:
        """Returns the solver's own settings (the keys not in SHARED_SAMPLER_KEYS, nor its name):
        the keyword arguments of its function in lvdiffusor.diffusion.samplers."""
        return {k: getattr(self, k) for k in type(self).model_fields if k not in SHARED_SAMPLER_KEYS and k != "name"}


# The sampler settings every solver shares (the fields of _Solver): another solver than params.yaml's
# keeps them (`lvd sample --solver`, `lvd bench diffusion`).
SHARED_SAMPLER_KEYS = tuple(_Solver.model_fields)


class Rk45Config(_Solver):
    name: Literal["rk45"]
    rtol: float = Field(gt=0, lt=1)
    atol: float = Field(gt=0, lt=1)
    denoise: bool


class EulerConfig(_Solver):
    name: Literal["euler"]
    steps: int = Field(ge=1, le=100_000)
    denoise: bool


class HeunConfig(_Solver):
    name: Literal["heun"]
    steps: int = Field(ge=1, le=10_000)
    rho: float = Field(gt=0)


class Dpm2Config(_Solver):
    name: Literal["dpm2"]
    steps: int = Field(ge=1, le=10_000)
    rho: float = Field(gt=0)


SOLVER_CONFIGS = {"rk45": Rk45Config, "euler": EulerConfig, "heun": HeunConfig, "dpm2": Dpm2Config}


def load_sampler_config(block: Any) -> _Solver:
    """Returns the validated `sampler` block (the model of the solver its `name` picks)."""
    return validate_choice(SOLVER_CONFIGS, block, "sampler", DiffusionConfigError)


# The models of the block that goals.draw_goals samples with: each solver's, where `guidance` may be
# left out or None, which samples unguided (the line-up's Ours (unguided) drops the block). Every
# other key is required, as in params.yaml: there is no value to fall back to outside conf/sampler/.
_DRAW_CONFIGS = {name: create_model(cls.__name__, __base__=cls, guidance=(GuidanceConfig | None, None))
                 for name, cls in SOLVER_CONFIGS.items()}


def load_draw_config(solver: str, block: Any) -> _Solver:
    """Returns the sampler block that `solver` samples with (params.yaml's `sampler`, its `name`
    optional), validated: a missing or bad key raises DiffusionConfigError in one line naming
    params.yaml's key ("params.yaml sampler.temperature: Field required"). The result's
    `guidance` is None where the block holds none."""
    if solver not in _DRAW_CONFIGS:
        raise DiffusionConfigError(f"params.yaml sampler.name: must be one of {list(_DRAW_CONFIGS)}, got {solver!r}")
    block = dict(to_dict(block))
    if "name" in block and block["name"] != solver:
        raise DiffusionConfigError(f"params.yaml sampler.name: {block['name']!r} is not the solver sampled with, {solver!r}")
    return validate_block(_DRAW_CONFIGS[solver], {**block, "name": solver}, "sampler", DiffusionConfigError)


# The sampler's nested blocks: a change may name one key of them (lvd bench capacity's
# sampler.guidance.KEY, the report rows of lvdiffusor.evaluation.methods).
NESTED_BLOCKS = ("guidance", "repulsion")


def merge_sampler(sampler: Mapping[str, Any], change: Mapping[str, Any]) -> dict[str, Any]:
    """Returns the sampler block with `change` applied: a nested block given as a mapping changes
    only the keys it names; any other value (None included) replaces the key's."""
    out = dict(sampler)
    for key, value in change.items():
        out[key] = {**(out.get(key) or {}), **value} if key in NESTED_BLOCKS and isinstance(value, Mapping) else value
    return out
