# @package _global_
# Shrinks every size so the whole chain runs in a few minutes (tests, CI): one domain (the office
# scenario, left hand; tests/test_fifth_domain.py runs a right-handed dinner domain through the
# same chain), one seed, a dozen scenes, a few training steps. Each stage process costs seconds
# of imports, MLflow set-up and DVC lock rewriting whatever its size: a second domain doubled
# the smoke repro (about 260 s against 130 s).
domain_names: [office_lefthanded]
seeds: [0]
domains:
  dinner_vanilla: {sizes: {train: 12, val: 4, test: 4}}
  dinner_lefthanded: {sizes: {train: 12, val: 4, test: 4}}
  office_vanilla: {sizes: {train: 12, val: 4, test: 4}}
  office_lefthanded: {sizes: {train: 12, val: 4, test: 4}}
train: {steps: 6, val_every_steps: 3, warmup_steps: 2, workers: 1}  # a few steps: starting workers would cost more
joint: {steps: 6}  # the joint model of the one domain that runs: as few steps as the others
eval: {num_samples: 2, gallery_scenes: 2, benchmark_scenes: 4, workers: 1}
sim: {num_scenes: 1}
