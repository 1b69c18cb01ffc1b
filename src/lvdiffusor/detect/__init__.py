"""Detection: the objects of a top-down image, in metres in the table frame.

Backends (Hydra group `detector`, each a class that its YAML file's `_target_` names): `pixels`,
the embedded pixel detector that segments and classifies the PNG; `grounding_dino`, GroundingDINO
through transformers (optional extra).
"""

from __future__ import annotations

from typing import Mapping

from lvdiffusor.config import instantiate
from lvdiffusor.detect.base import Detector, DetectorError, detect_all
from lvdiffusor.detect.config import GroundingDinoConfig, PixelsConfig, load_detector_config
from lvdiffusor.detect.metrics import DetectionCounts, match, score_scene, score_scenes
from lvdiffusor.detect.overlay import OverlayPanel, overlay_grid
from lvdiffusor.domains import Domain

BACKENDS = ("pixels", "grounding_dino")


def make_detector(cfg: Mapping, domain: Domain) -> Detector:
    """Returns the detector that the `detector` block's `_target_` names (Hydra's instantiate),
    built as target(block, domain); a bad value of the block raises DetectorError naming its key."""
    return instantiate(cfg, "detector", DetectorError, domain)


__all__ = [
    "BACKENDS",
    "DetectionCounts",
    "Detector",
    "DetectorError",
    "GroundingDinoConfig",
    "PixelsConfig",
    "OverlayPanel",
    "detect_all",
    "load_detector_config",
    "make_detector",
    "match",
    "overlay_grid",
    "score_scene",
    "score_scenes",
]
