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
  - sampler/guidance@sampler.guidance: collision
  - eval: default
  - sim: default
  - joint: default
  - _self_                  # this file's own keys, before the profile and experiment that may override them
  - profile: default
  - optional experiment: null

# The domains are the `domain@domains.NAME: NAME` entries above: that list is their one home
# (a new domain is one file in conf/domain/ and one entry there). dvc.yaml's foreach iterates
# domain_names, which is those names unless a profile runs fewer (the smoke profile does).
domain_names: ${oc.dict.keys:domains}
# The dataset variants stage train builds per domain: those the code builds (lvdiffusor.dataset_variants.SOURCE_OF), checked.
variants: [full, no_llm, no_vlm]
# `seed` seeds the data (prompts, images, reasoner); `seeds` are the training and evaluation
# replicates: one model per domain, variant and seed, and every method evaluated with each, so the
# report gives a mean with a 95% interval over them (the first also drives `execute`).
seed: 0
seeds: [0, 1, 2]
# The ablations (w/o LLM, w/o VLM) train and are evaluated with the first ablation_seed_count of
# `seeds` (null: all of them, the default, so their rows have intervals as ours do: one seed is
# one model's luck; docs/diffusion.md, "Seeds of the ablations"). 1 saves 2/3 of their training.
ablation_seed_count: null
# The image stages can run one shard of their scenes (`shard=i/n`, e.g. with a Hydra launcher:
# python stages/imagine.py --domain D -m 'shard=0/2,1/2' hydra/launcher=joblib), then merge
# them with --merge n. null: the whole stage in one process (what dvc repro does).
shard: null
tracking:
  # Relative paths are resolved against the repository root, so queued DVC experiments
  # (which run in .dvc/tmp/exps) log to the same store.
  uri: mlflow.db
  artifacts: mlartifacts
