"""Detection: the objects of a top-down image, in metres in the table frame.

Backends (Hydra group `detector`): `pixels`, the embedded pixel detector that segments and
classifies the PNG; `grounding_dino`, GroundingDINO through transformers (optional extra).
"""

from __future__ import annotations

from typing import Mapping

from lvdiffusor.detect.base import Detector, DetectorError, detect_all
from lvdiffusor.detect.metrics import DetectionCounts, match, score_scene, score_scenes
from lvdiffusor.detect.overlay import OverlayPanel, overlay_grid
from lvdiffusor.domains import Domain

BACKENDS = ("pixels", "grounding_dino")


def make_detector(cfg: Mapping, domain: Domain) -> Detector:
    """Returns the detector that cfg["name"] names, set up for the domain."""
    name = cfg.get("name")
    if name == "pixels":
        from lvdiffusor.detect.pixels import PixelDetector

        return PixelDetector(cfg, domain)
    if name == "grounding_dino":
        from lvdiffusor.detect.grounding_dino import GroundingDinoDetector

        return GroundingDinoDetector(cfg, domain)
    raise DetectorError(f"detector.name {name!r} is not one of {list(BACKENDS)}")


__all__ = [
    "BACKENDS",
    "DetectionCounts",
    "Detector",
    "DetectorError",
    "OverlayPanel",
    "detect_all",
    "make_detector",
    "match",
    "overlay_grid",
    "score_scene",
    "score_scenes",
]
