"""The validated `eval` block of params.yaml (conf/eval/default.yaml): every key required, none
unknown; a bad value is one line naming it ("params.yaml eval.num_samples: ...")."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from lvdiffusor.config import StrictBlock, validate_block
from lvdiffusor.errors import LvdError


class EvalConfigError(LvdError, ValueError):
    """The `eval` block holds an unusable value."""


class KLBlock(StrictBlock):
    grid_size: int = Field(ge=8, le=1024)
    bandwidth: Literal["scott", "silverman"] | float
    min_std: float = Field(ge=0, le=1)
    floor: float = Field(ge=0, lt=1)
    yaw_bins: int = Field(ge=8, le=3600)
    yaw_std_deg: float = Field(gt=0, le=90)


class DalleBotBlock(StrictBlock):
    max_attempts: int = Field(ge=1, le=1000)


class RandNoCollBlock(StrictBlock):
    max_tries: int = Field(ge=1, le=100_000)
    max_restarts: int = Field(ge=1, le=100_000)


class EvalConfig(StrictBlock):
    num_samples: int = Field(ge=1, le=1000)
    kl: KLBlock
    dallebot: DalleBotBlock
    workers: int = Field(ge=0, le=64)  # 0: one per core
    rand_no_coll: RandNoCollBlock
    gallery_scenes: int = Field(ge=0, le=100)
    benchmark_scenes: int | None = Field(ge=1)


def load_eval_config(block: Any) -> EvalConfig:
    """Returns the validated `eval` block; a bad value raises EvalConfigError naming the key."""
    return validate_block(EvalConfig, block, "eval", EvalConfigError)
