# Domain office_vanilla: the office scenario for a right-handed user.
defaults:
  - /scenario/office@_here_
  - _self_

name: office_vanilla
title: "OfficeDesk (Vanilla)"       # how figures and the report name it (the paper's name)
handedness: right
prompt:
  functional_layout: right-handed layout
# Dataset sizes: 3x the paper's training examples (its 132 / 165 / 161 were set by GPT-4 and SDXL
# costs; the data-scaling study in reports/README.md), a validation split, and 30 test examples.
# `oversample` draws extra prompts so that rejected scenes still leave these sizes: the pixel
# detector misses objects that overlap (recall ~0.83 overall), and refine rejects a scene that
# lacks a required object, so about 40% of dinner and 30% of office scenes are rejected.
sizes: {train: 495, val: 20, test: 30, oversample: 1.6}
