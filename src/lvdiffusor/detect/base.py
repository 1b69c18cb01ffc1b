"""The detector protocol: a top-down image in, the objects it shows out (metres, table frame)."""

from __future__ import annotations

from typing import Protocol, Sequence, runtime_checkable

from PIL import Image

from lvdiffusor.errors import LvdError
from lvdiffusor.scene import SceneObject


class DetectorError(LvdError, RuntimeError):
    """A detector cannot run: a missing extra, missing weights, or an unusable image."""


@runtime_checkable
class Detector(Protocol):
    """Finds the objects of the domain's vocabulary in a top-down image of the workspace.

    The image covers exactly the workspace (lvdiffusor.scene.PixelFrame.for_image); each
    returned SceneObject is an axis-aligned box in metres in the table frame, with a confidence
    in [0, 1].
    """

    name: str

    def detect(self, image: Image.Image) -> list[SceneObject]:
        ...


def detect_all(detector: Detector, images: Sequence[Image.Image]) -> list[list[SceneObject]]:
    """Returns the detections of each image, batched when the backend can batch."""
    batched = getattr(detector, "detect_batch", None)
    if callable(batched):
        return list(batched(list(images)))
    return [detector.detect(im) for im in images]
