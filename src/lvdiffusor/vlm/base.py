"""The VLM protocol: prompts and seeds in, one top-down image of the workspace per prompt out."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, Sequence, runtime_checkable

from PIL import Image

from lvdiffusor.errors import LvdError
from lvdiffusor.scene import SceneObject


class VlmError(LvdError, RuntimeError):
    """A VLM backend cannot run (a missing library, weights or device) or a prompt failed."""


class VlmSetupError(VlmError):
    """The backend cannot start at all (no library, weights or GPU): the run stops."""


@dataclass
class GeneratedImage:
    """One generated image covering exactly the workspace (PixelFrame.for_image works on it).

    `truth` is what a procedural renderer drew (table frame, metres), None for a real model;
    `mistakes` names the faults the renderer injected on purpose (for the stage's report).
    """

    image: Image.Image
    truth: list[SceneObject] | None
    mistakes: tuple[str, ...] = field(default=())


@runtime_checkable
class Vlm(Protocol):
    """A text-to-image backend."""

    name: str

    def generate(self, prompts: Sequence[str], seeds: Sequence[int]) -> list[GeneratedImage]:
        """Returns one image per prompt; image i depends only on prompts[i] and seeds[i]."""
        ...
