"""The validated `detector` block of params.yaml (conf/detector/*.yaml): one model per backend,
every key required, so the YAML is the one home of the thresholds and a misspelt key is an
error, not a silently ignored setting."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from lvdiffusor.config import StrictBlock, validate_choice
from lvdiffusor.detect.base import DetectorError


class PixelsConfig(StrictBlock):
    name: Literal["pixels"]
    chroma_threshold: float = Field(gt=0)
    bright_threshold: float = Field(gt=0)
    dark_threshold: float = Field(gt=0)
    min_area_m2: float = Field(ge=0)
    column_gap_m: float = Field(ge=0)
    split_misfit: float = Field(ge=0)
    good_fit: float = Field(ge=0)
    atypical: float = Field(ge=0)
    max_misfit: float = Field(ge=0)
    size_scale: float = Field(gt=0)
    min_confidence: float = Field(ge=0, le=1)
    turn_min_deg: float = Field(ge=0, le=45)  # a blob's smallest box turned by less is upright
    turn_min_gain: float = Field(ge=0, lt=1)  # ... or one whose smallest box is not this much smaller than its upright box
    border_px: float = Field(ge=0)  # a turned box leaving the photo by at most this much is moved in
    prototypes: str | None  # null: the packaged pixel_prototypes.json


class GroundingDinoConfig(StrictBlock):
    name: Literal["grounding_dino"]
    model: str
    local_path: str | None
    threshold: float = Field(ge=0, le=1)
    text_threshold: float = Field(ge=0, le=1)
    nms_iou: float = Field(gt=0, le=1)
    cross_class_iou: float = Field(gt=0, le=1)
    batch_size: int = Field(ge=1)


CONFIGS = {"pixels": PixelsConfig, "grounding_dino": GroundingDinoConfig}


def load_detector_config(block: Any) -> PixelsConfig | GroundingDinoConfig:
    """Returns the validated model of a `detector` block (a dict, a DictConfig or a model
    already); a bad value raises DetectorError naming the key ("params.yaml detector.x: ...")."""
    return validate_choice(CONFIGS, block, "detector", DetectorError)
