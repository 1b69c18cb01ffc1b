"""The validated `sim` block of params.yaml: physics, arm, suction, planner and the bodies."""

from __future__ import annotations

import math
from typing import Literal, Mapping

from pydantic import Field

from lvdiffusor.config import StrictBlock, validate_block
from lvdiffusor.errors import LvdError


class SimConfigError(LvdError, ValueError):
    """The sim block of params.yaml is missing a key or holds an invalid value."""


class ArmConfig(StrictBlock):
    scale: float = Field(gt=0)
    base_offset: float = Field(ge=0)
    base_height: float
    joint_speed: float = Field(gt=0)
    joint_force: float = Field(gt=0)
    position_gain: float = Field(gt=0, le=1)
    settle_tolerance: float = Field(gt=0)
    cartesian_step: float = Field(gt=0)
    turn_step: float = Field(gt=0, le=0.5)


class IKConfig(StrictBlock):
    refinements: int = Field(ge=1)
    tolerance: float = Field(gt=0)


class SuctionConfig(StrictBlock):
    tip_length: float = Field(gt=0)
    tip_radius: float = Field(gt=0)
    approach_clearance: float = Field(gt=0)
    lowering_speed: float = Field(gt=0)
    lowering_depth: float = Field(gt=0)
    lift_clearance: float = Field(ge=0)


class PlannerConfig(StrictBlock):
    goal_clearance: float = Field(ge=0)
    free_place_step: float = Field(gt=0)
    free_place_margin: float = Field(ge=0)


class ArrangementConfig(StrictBlock):
    region: float = Field(gt=0, le=1)
    gap: float = Field(ge=0)
    attempts: int = Field(ge=1)
    random_yaw: bool


class RenderConfig(StrictBlock):
    width: int = Field(ge=16)
    gif_width: int = Field(ge=16)
    gif_frame_steps: int = Field(ge=1)


class BodySpec(StrictBlock):
    """The primitive a category is simulated as."""

    shape: Literal["box", "cylinder"]
    height: float = Field(gt=0)
    mass: float = Field(gt=0)
    friction: float = Field(ge=0)
    rgba: tuple[float, float, float, float]


class SimConfig(StrictBlock):
    time_step: float = Field(gt=0)
    solver_iterations: int = Field(ge=1)
    table_height: float = Field(gt=0)
    table_margin: float = Field(ge=0)
    success_tolerance: float = Field(gt=0)
    success_yaw_tolerance_deg: float = Field(gt=0, le=180)
    knocked_over_tilt_deg: float = Field(gt=0, lt=90)
    max_speed: float = Field(gt=0)
    num_scenes: int = Field(ge=1)
    scene_seed: int = Field(ge=0)
    max_steps_per_action: int = Field(ge=1)
    workers: int = Field(ge=0)
    repair_goals: bool
    arm: ArmConfig
    ik: IKConfig
    suction: SuctionConfig
    planner: PlannerConfig
    arrangement: ArrangementConfig
    render: RenderConfig
    categories: dict[str, BodySpec]

    @property
    def success_yaw_tolerance(self) -> float:
        return math.radians(self.success_yaw_tolerance_deg)

    @property
    def knocked_over_tilt(self) -> float:
        return math.radians(self.knocked_over_tilt_deg)

    def body(self, category: str) -> BodySpec:
        """Returns the primitive of `category`; raises SimConfigError when the table lacks it."""
        try:
            return self.categories[category]
        except KeyError:
            raise SimConfigError(
                f"params.yaml sim.categories has no body for category {category!r}; "
                f"add it to conf/sim/default.yaml"
            ) from None

    def with_overrides(self, **changes) -> "SimConfig":
        """Returns a copy with top-level fields (or nested models) replaced, validated again."""
        data = self.model_dump()
        for key, value in changes.items():
            if isinstance(value, Mapping) and isinstance(data.get(key), dict):
                data[key] = {**data[key], **value}
            else:
                data[key] = value
        return load_sim_config(data)


def load_sim_config(block: Mapping) -> SimConfig:
    """Returns the validated SimConfig of params.yaml's `sim` block (a dict or DictConfig)."""
    return validate_block(SimConfig, block, "sim", SimConfigError)
