"""Text-to-image backends (the paper's VLM), chosen by the Hydra group `vlm`.

`make_vlm(cfg, domain)` returns an object with `generate(prompts, seeds) -> [GeneratedImage]`, of
the class that the block's `_target_` names: conf/vlm/procedural.yaml (the embedded default, no
weights) or conf/vlm/sdxl.yaml (diffusers, optional extra). A new backend is a class and a YAML file.
"""

from __future__ import annotations

from typing import Mapping

from lvdiffusor.config import instantiate
from lvdiffusor.domains import Domain
from lvdiffusor.vlm.base import GeneratedImage, Vlm, VlmError, VlmSetupError
from lvdiffusor.vlm.config import ErrorRates, ProceduralConfig, SdxlConfig, load_vlm_config

__all__ = ["BACKENDS", "ErrorRates", "GeneratedImage", "ProceduralConfig", "SdxlConfig", "Vlm", "VlmError",
           "VlmSetupError", "load_vlm_config", "make_vlm"]

BACKENDS = ("procedural", "sdxl")


def make_vlm(cfg: Mapping, domain: Domain) -> Vlm:
    """Returns the VLM backend that the `vlm` block's `_target_` names (Hydra's instantiate), built
    as target(block, domain); a bad value of the block raises VlmSetupError naming its key."""
    return instantiate(cfg, "vlm", VlmSetupError, domain)
