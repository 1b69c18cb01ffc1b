# The one source of configuration. `params.yaml` is this file composed (lvd params --write);
# stages read params.yaml so that `dvc repro` and `dvc exp run -S key=value` both work.
defaults:
  - domain@domains.dinner_vanilla: dinner_vanilla
  - domain@domains.dinner_lefthanded: dinner_lefthanded
  - domain@domains.office_vanilla: office_vanilla
  - domain@domains.office_lefthanded: office_lefthanded
  - vlm: procedural
  - detector: pixels
  - llm: rules
  - model: graph_score
  - train: default
  - sampler: heun
  - eval: default
  - sim: default
  - profile: default
  - optional experiment: null
  - _self_

# Iterated by dvc.yaml's foreach; keep in step with `domains`.
domain_names: [dinner_vanilla, dinner_lefthanded, office_vanilla, office_lefthanded]
variants: [full, no_llm, no_vlm]
seed: 0
tracking:
  # Relative paths are resolved against the repository root, so queued DVC experiments
  # (which run in .dvc/tmp/exps) log to the same store.
  uri: mlflow.db
  artifacts: mlartifacts
