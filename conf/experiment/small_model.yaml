# @package _global_
# A named experiment: a smaller score network, trained for fewer epochs, sampled with Euler.
# Select it with `dvc exp run -S experiment=small_model` or `lvd params --write experiment=small_model`.
defaults:
  - override /sampler: euler

model:
  hidden: 64
train:
  epochs: 100
sampler:
  steps: 100
