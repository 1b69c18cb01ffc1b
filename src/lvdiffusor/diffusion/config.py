"""The validated `model` block of params.yaml (conf/model/): every key required, none unknown, so
the YAML is the one home of the values and a misspelt key or a bad value is one line naming it
("params.yaml model.hidden: Input should be greater than 0"). The `sampler` block's models are in
lvdiffusor.diffusion.sampler_config, so that stage train, which reads this module, does not rerun
for a change to how goals are sampled."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from lvdiffusor.config import StrictBlock, validate_block
from lvdiffusor.errors import LvdError


class DiffusionConfigError(LvdError, ValueError):
    """The `model` or `sampler` block holds an unusable value."""


class ModelConfig(StrictBlock):
    """The score network and its SDE (conf/model/graph_score.yaml)."""

    name: Literal["graph_score"]
    hidden: int = Field(ge=1, le=4096)
    category_embedding: int = Field(ge=1, le=1024)
    time_embedding: int = Field(ge=2, le=1024, multiple_of=2)
    fourier_scale: float = Field(gt=0, le=1e4)  # MAX_FOURIER_SCALE of diffusion/model.py (ours: 16)
    sigma_data: float = Field(gt=0)
    layers: int = Field(ge=2, le=16)
    attention_heads: int = Field(ge=0, le=64)
    # How the state holds each object's yaw (lvdiffusor.diffusion.pose.ORIENTATIONS): none
    # (positions only, the paper's model), embedded (cos k yaw, sin k yaw) or wrapped (k yaw).
    orientation: Literal["none", "embedded", "wrapped"]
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



def load_model_config(block: Any) -> ModelConfig:
    """Returns the validated `model` block; a bad value raises DiffusionConfigError naming the key."""
    return validate_block(ModelConfig, block, "model", DiffusionConfigError)
