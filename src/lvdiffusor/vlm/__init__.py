"""Text-to-image backends (the paper's VLM), chosen by the Hydra group `vlm`.

`make_vlm(cfg, domain)` returns an object with `generate(prompts, seeds) -> [GeneratedImage]`:
`procedural` (embedded default, no weights) or `sdxl` (diffusers, optional extra).
"""

from __future__ import annotations

from typing import Mapping

from lvdiffusor.domains import Domain
from lvdiffusor.vlm.base import GeneratedImage, Vlm, VlmError, VlmSetupError
from lvdiffusor.vlm.runner import ImagineRun, contact_sheet, imagine_prompts

__all__ = ["BACKENDS", "GeneratedImage", "ImagineRun", "Vlm", "VlmError", "VlmSetupError", "contact_sheet", "imagine_prompts", "make_vlm"]

BACKENDS = ("procedural", "sdxl")


def make_vlm(cfg: Mapping, domain: Domain) -> Vlm:
    """Returns the VLM backend named by cfg["name"], set up for `domain`."""
    if hasattr(cfg, "_metadata"):  # an OmegaConf node
        from omegaconf import OmegaConf

        cfg = OmegaConf.to_container(cfg, resolve=True)
    name = cfg.get("name")
    if name == "procedural":
        from lvdiffusor.vlm.procedural import ProceduralVlm

        return ProceduralVlm(cfg, domain)
    if name == "sdxl":
        from lvdiffusor.vlm.sdxl import SdxlVlm

        return SdxlVlm(cfg, domain)
    raise VlmSetupError(f"vlm.name: unknown backend {name!r}; choose one of {list(BACKENDS)}")
