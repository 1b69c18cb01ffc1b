"""The validated `vlm` block of params.yaml (conf/vlm/*.yaml): one model per backend, every
key required, so the YAML is the one home of the defaults and a misspelt key is an error."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import Field, TypeAdapter, ValidationError, field_validator, model_validator

from lvdiffusor.config import StrictBlock, first_error, repo_root, validate_choice
from lvdiffusor.vlm.base import VlmSetupError


class ErrorRates(StrictBlock):
    """Per-scene probabilities of each mistake, the position noise of every object (m), and the
    per-object probability of a turn no photo convention gives (`askew`: a knife askew, a keyboard
    turned), by a magnitude drawn uniformly from `askew_deg` (degrees), either way."""

    missing_object: float = Field(ge=0, le=1)
    duplicate_object: float = Field(ge=0, le=1)
    unexpected_object: float = Field(ge=0, le=1)
    ignore_handedness: float = Field(ge=0, le=1)
    sloppy: float = Field(ge=0, le=1)
    jitter: float = Field(ge=0)
    sloppy_scatter: float = Field(ge=0)
    askew: float = Field(ge=0, le=1)
    askew_deg: tuple[float, float]

    @model_validator(mode="after")
    def _askew_range(self) -> "ErrorRates":
        lo, hi = self.askew_deg
        if not 0 <= lo <= hi <= 180:
            raise ValueError(f"askew_deg must satisfy 0 <= min <= max <= 180, got {lo}, {hi}")
        return self


Spread = tuple[float, float]  # (mean, standard deviation) of a normal draw, metres (degrees for a yaw)


class PhotoMode(StrictBlock):
    """One way photos show an object: where it lies relative to an anchor, with its spread.

    at: beside (left or right of the anchor, past anything already there; `dy` the offset of the
    centres), above / below (the far / near side of the anchor, `dx` the offset of the centres),
    resting (on the anchor or under it, overlapping it: the napkin under the fork, the bowl on the
    plate; the drawing's layers decide which is seen on top; `dx`, `dy` the offsets), corner
    (a back corner of the workspace on `side`, past anything already there). `gap` is the
    clearance between the boxes (to the edges for a corner). Sides and `dx` are of the canonical
    right-handed photo; a left-handed one is its mirror. `anchor` lists categories tried in order
    (the first one drawn is used); a mode none of whose anchors is drawn passes to the next mode.
    `yaw` (degrees, counter-clockwise from +x, of the canonical photo) is how the object lies: 0
    upright (cutlery along the line of sight, a keyboard square to the user), 90 across (a dessert
    spoon above the plate); a round object's is ignored. The placement keeps apart the axis-aligned
    boxes around the turned objects.
    """

    p: float = Field(ge=0, le=1)
    at: Literal["beside", "above", "below", "resting", "corner"]
    anchor: list[str]
    side: Literal["left", "right"] | None
    gap: Spread
    dx: Spread
    dy: Spread
    yaw: Spread

    @model_validator(mode="after")
    def _shape(self) -> "PhotoMode":
        if (self.at in ("beside", "corner")) != (self.side is not None):
            raise ValueError("`side` is required for at=beside and at=corner, and only for them")
        if (self.at == "corner") == bool(self.anchor):
            raise ValueError("`anchor` lists categories for every `at` but corner, which has none")
        if min(self.gap[1], self.dx[1], self.dy[1], self.yaw[1]) < 0:
            raise ValueError("a spread's standard deviation must be >= 0")
        return self


class PhotoRoot(StrictBlock):
    """The object a photo is composed around (the plate, the keyboard): its centre's x and the
    clearance of its near edge to the front of the workspace, and the size assumed for it where
    a scene lacks it (the others are still placed around where it would be), and its yaw (degrees)."""

    category: str
    x: Spread
    front_gap: Spread
    size: tuple[float, float]
    yaw: Spread


class PhotoConventions(StrictBlock):
    """Where photos of tidy scenes of one scenario put each object: the procedural VLM's world.

    Written from the `sources` named, not from the project's functional rules: where photos and
    the rules disagree, these follow the photos. `objects` is placed in order (anchors first);
    its modes' p sum to 1 per object (a mode of p 0 is a fallback only). A second instance of an
    object lies beside the first, `repeat_gap` apart; an object no mode places goes to a free spot.
    """

    sources: list[str] = Field(min_length=1)
    root: PhotoRoot
    repeat_gap: Spread
    objects: dict[str, list[PhotoMode]]

    @model_validator(mode="after")
    def _modes(self) -> "PhotoConventions":
        for name, modes in self.objects.items():
            if not modes:
                raise ValueError(f"objects.{name}: at least one mode")
            total = sum(m.p for m in modes)
            if abs(total - 1.0) > 1e-6:
                raise ValueError(f"objects.{name}: the modes' p sum to {total:g}, not 1")
        return self


class ProceduralConfig(StrictBlock):
    name: Literal["procedural"]
    # Draw each object at its photo yaw, with the turning mistakes (true), or every object upright
    # (false: exactly what the VLM drew before yaws existed).
    orientations: bool
    pixels_per_metre: float = Field(gt=0)
    noise_sigma: float = Field(ge=0)
    batch_size: int = Field(ge=1)
    errors: ErrorRates
    # scenario -> its photo conventions; in params.yaml the YAML file that holds them (relative to
    # the project root: conf/vlm/conventions/photos.yaml), so that DVC tracks their ~600 lines by a
    # hash rather than copying them into dvc.lock for every stage that draws
    conventions: dict[str, PhotoConventions]

    @field_validator("conventions", mode="before")
    @classmethod
    def _conventions_file(cls, value: Any) -> Any:
        return read_conventions(value) if isinstance(value, (str, Path)) else value


class SdxlConfig(StrictBlock):
    name: Literal["sdxl"]
    model: str | None
    local_path: str | None
    device: str
    num_inference_steps: int = Field(ge=1)
    guidance_scale: float = Field(ge=0)
    batch_size: int = Field(ge=1)
    resolution: int = Field(ge=8, multiple_of=8)
    pixels_per_metre: float | None = Field(gt=0)

    @model_validator(mode="after")
    def _weights(self) -> "SdxlConfig":
        if not (self.local_path or self.model):
            raise ValueError("model or local_path must name the SDXL weights")
        return self


CONFIGS = {"procedural": ProceduralConfig, "sdxl": SdxlConfig}


def read_conventions(path: str | Path, root: Path | None = None) -> dict[str, PhotoConventions]:
    """Returns the photo conventions of a YAML file (relative paths from the project root),
    checked; a missing, unreadable or malformed file raises ValueError naming it and the field."""
    import yaml

    file = Path(path)
    if not file.is_absolute():
        file = (root or repo_root()) / file
    try:
        data = yaml.safe_load(file.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise ValueError(f"{path}: not a readable YAML file: {' '.join(str(err).split())[:200]}") from None
    if not isinstance(data, dict) or not data:
        raise ValueError(f"{path}: must map each scenario to its photo conventions")
    try:
        return TypeAdapter(dict[str, PhotoConventions]).validate_python(data)
    except ValidationError as err:
        loc, msg = first_error(err)
        raise ValueError(f"{path}: {loc}: {msg}") from None


def load_vlm_config(block: Any) -> ProceduralConfig | SdxlConfig:
    """Returns the validated model of a `vlm` block (a dict, a DictConfig or a model already);
    a bad value raises VlmSetupError naming the key, e.g. "params.yaml vlm.errors.sloppy: ..."."""
    return validate_choice(CONFIGS, block, "vlm", VlmSetupError)
