# @package _global_
# A named experiment: a VLM that almost always ignores the requested handedness, to see how
# much the LLM refinement has to repair (compare `dvc metrics diff` of reports/*/dataset.json).
vlm:
  errors:
    ignore_handedness: 0.95
