# Domain office_vanilla: the office scenario for a right-handed user.
defaults:
  - /scenario/office@_here_
  - _self_

name: office_vanilla
title: "OfficeDesk (Vanilla)"       # how figures and the report name it (the paper's name)
handedness: right
prompt:
  functional_layout: right-handed layout
# Dataset sizes: 10x the paper's 165 training examples (its sizes were set by GPT-4 and SDXL costs;
# docs/diffusion.md, "Data scaling"), a validation split, and 30 test examples. With today's
# sampler, 10x lowered val coverage by 6% against 3x (0.0405 against 0.0433, 3 seeds x 4 runs),
# at about 100 s more of images, detections and refinement per `dvc repro`; office_vanilla is the
# domain where val puts ours nearest DALL-E-Bot-style, so the repro's time is spent here.
# `oversample` draws extra prompts so that rejected scenes still leave these sizes: the pixel
# detector misses objects that overlap (recall ~0.83 overall), and refine rejects a scene that
# lacks a required object, so about 40% of dinner and 30% of office scenes are rejected.
sizes: {train: 1650, val: 20, test: 30, oversample: 1.6}
