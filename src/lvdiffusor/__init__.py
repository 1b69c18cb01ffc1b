"""LVDiffusor: functional rearrangement goals from large models, distilled into a diffusion model."""

__version__ = "0.1.0"
