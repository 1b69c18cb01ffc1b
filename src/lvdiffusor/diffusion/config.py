"""The validated `model` and `sampler` blocks of params.yaml (conf/model/, conf/sampler/): every
key required, none unknown, so the YAML is the one home of the values and a misspelt key or a
bad value is one line naming it ("params.yaml model.hidden: Input should be greater than 0")."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Literal, get_args

from pydantic import Field, model_validator

from lvdiffusor.config import StrictBlock, validate_block, validate_choice
from lvdiffusor.errors import LvdError


class DiffusionConfigError(LvdError, ValueError):
    """The `model` or `sampler` block holds an unusable value."""


class ModelConfig(StrictBlock):
    """The score network and its SDE (conf/model/graph_score.yaml)."""

    name: Literal["graph_score"]
    hidden: int = Field(ge=1, le=4096)
    category_embedding: int = Field(ge=1, le=1024)
    time_embedding: int = Field(ge=2, le=1024, multiple_of=2)
    fourier_scale: float = Field(gt=0)
    sigma_data: float = Field(gt=0)
    layers: int = Field(ge=2, le=16)
    attention_heads: int = Field(ge=0, le=64)
    sigma_min: float = Field(gt=0)
    sigma_max: float = Field(gt=0, le=1e4)
    eps: float = Field(gt=0, lt=1)

    @model_validator(mode="after")
    def _consistent(self) -> ModelConfig:
        if self.sigma_min >= self.sigma_max:
            raise ValueError(f"sigma_min ({self.sigma_min}) must be below sigma_max ({self.sigma_max})")
        if self.attention_heads and self.hidden % self.attention_heads:
            raise ValueError(f"hidden ({self.hidden}) must be a multiple of attention_heads ({self.attention_heads})")
        return self


class GuidanceConfigError(LvdError, ValueError):
    """The `sampler.guidance` block holds an unusable value."""


class GuidanceConfig(StrictBlock):
    """The `sampler.guidance` block (conf/sampler/guidance/*.yaml); weight 0 samples unguided
    (lvdiffusor.diffusion.guidance says what each key does)."""

    weight: float = Field(ge=0.0, le=2.0)
    sigma_start: float = Field(gt=0.0)
    sigma_full: float = Field(gt=0.0)
    iterations: int = Field(ge=1, le=100)
    clearance: float = Field(ge=0.0, le=0.05)
    inset: float = Field(ge=0.0, le=0.05)
    support: bool  # a stacked object touching its support must stand on it (guidance.py)

    @model_validator(mode="after")
    def _ramp(self) -> GuidanceConfig:
        if self.sigma_full > self.sigma_start:
            raise ValueError(f"sigma_full ({self.sigma_full}) must not exceed sigma_start ({self.sigma_start})")
        return self

    @classmethod
    def from_mapping(cls, cfg: Mapping[str, Any] | None) -> GuidanceConfig | None:
        """Returns the validated block, or None for no block or weight 0 (unguided sampling)."""
        if cfg is None:
            return None
        model = validate_block(cls, cfg, "sampler.guidance", GuidanceConfigError)
        return model if model.weight > 0 else None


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


def load_model_config(block: Any) -> ModelConfig:
    """Returns the validated `model` block; a bad value raises DiffusionConfigError naming the key."""
    return validate_block(ModelConfig, block, "model", DiffusionConfigError)


def load_sampler_config(block: Any) -> _Solver:
    """Returns the validated `sampler` block (the model of the solver its `name` picks)."""
    return validate_choice(SOLVER_CONFIGS, block, "sampler", DiffusionConfigError)
