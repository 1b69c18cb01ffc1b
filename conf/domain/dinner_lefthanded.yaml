# Domain dinner_lefthanded: the dinner scenario for a left-handed user.
defaults:
  - /scenario/dinner@_here_
  - _self_

name: dinner_lefthanded
title: "DinnerTable (Left-handed)"       # how figures and the report name it (the paper's name)
handedness: left
prompt:
  functional_layout: left-handed layout
# Dataset sizes: 3x the paper's training examples (its 132 / 165 / 161 were set by GPT-4 and SDXL
# costs; the data-scaling study in reports/README.md), a validation split, and 30 test examples.
# 10x (1,320) kept the rules more often on the pipeline's test split (0.963 against 0.947, seed 0)
# but not on the benchmark's hand-made layouts (0.909 against 0.912, coverage 0.1669 against
# 0.1658): more of the generator's scenes fit the generator's test scenes better, not new layouts,
# and they would cost about 2,000 more images to draw and detect in every `dvc repro`.
# `oversample` draws extra prompts so that rejected scenes still leave these sizes: the pixel
# detector misses objects that overlap (recall ~0.83 overall), and refine rejects a scene that
# lacks a required object, so about 40% of dinner and 30% of office scenes are rejected.
sizes: {train: 396, val: 16, test: 30, oversample: 2.2}
