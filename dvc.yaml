# The LVDiffusor chain (DESIGN.md section 1), run per domain. Stages read params.yaml.
# Each stage's code is its script's record, data/code/NAME.json (stage code: the script and its import
# closure, with their hashes); its params are the keys it reads (tests/test_declarations.py).
stages:
  code:
    cmd: python stages/code.py
    deps:
    - stages
    - src/lvdiffusor
    - conf/vlm
    - conf/detector
    - conf/llm
    outs:
    - data/code
  prompts:
    foreach: ${domain_names}
    do:
      cmd: python stages/prompts.py --domain ${item}
      deps:
      - data/code/prompts.json
      params:
      - seed
      - domains.${item}.name
      - domains.${item}.vocabulary
      - domains.${item}.required
      - domains.${item}.optional
      - domains.${item}.companions
      - domains.${item}.max_objects
      - domains.${item}.prompt
      - domains.${item}.sizes
      outs:
      - data/${item}/prompts.parquet


  imagine:
    foreach: ${domain_names}
    do:
      cmd: python stages/imagine.py --domain ${item}
      deps:
      - data/code/imagine.json
      - conf/vlm/conventions
      - data/${item}/prompts.parquet
      params:
      - vlm
      - domains.${item}.name
      - domains.${item}.scenario
      - domains.${item}.vocabulary
      - domains.${item}.rules
      - domains.${item}.stacking
      - domains.${item}.workspace
      outs:
      - data/${item}/images
      - data/${item}/vlm_truth.parquet
      - reports/domains/${item}/imagine.json:
          cache: false


  detect:
    foreach: ${domain_names}
    do:
      cmd: python stages/detect.py --domain ${item}
      deps:
      - data/code/detect.json
      - data/${item}/images
      - data/${item}/prompts.parquet
      - data/${item}/vlm_truth.parquet
      params:
      - detector
      - vlm.name
      - domains.${item}.name
      - domains.${item}.scenario
      - domains.${item}.vocabulary
      - domains.${item}.stacking
      - domains.${item}.workspace
      outs:
      - data/${item}/detections.parquet
      - reports/domains/${item}/detections_overlay.png:
          cache: false
      - reports/domains/${item}/detect.json:
          cache: false


  refine:
    foreach: ${domain_names}
    do:
      cmd: python stages/refine.py --domain ${item}
      deps:
      - data/code/refine.json
      - conf/llm/examples
      - data/${item}/detections.parquet
      params:
      - llm
      - domains.${item}.name
      - domains.${item}.scenario
      - domains.${item}.handedness
      - domains.${item}.vocabulary
      - domains.${item}.workspace
      - domains.${item}.required
      - domains.${item}.optional
      - domains.${item}.companions
      - domains.${item}.max_objects
      - domains.${item}.rules
      - domains.${item}.orientation_rules
      - domains.${item}.stacking
      outs:
      - data/${item}/refined.parquet
      - data/${item}/rejections.parquet
      - data/${item}/transcripts.jsonl
      - llm_cache/${item}/refine:
          persist: true
      - reports/domains/${item}/refine.json:
          cache: false


  imagine_text_only:
    foreach: ${domain_names}
    do:
      cmd: python stages/imagine_text_only.py --domain ${item}
      deps:
      - data/code/imagine_text_only.json
      - conf/llm/examples
      - data/${item}/prompts.parquet
      params:
      - llm
      - domains.${item}.name
      - domains.${item}.scenario
      - domains.${item}.handedness
      - domains.${item}.vocabulary
      - domains.${item}.workspace
      - domains.${item}.required
      - domains.${item}.optional
      - domains.${item}.companions
      - domains.${item}.max_objects
      - domains.${item}.rules
      - domains.${item}.orientation_rules
      - domains.${item}.stacking
      outs:
      - data/${item}/text_only.parquet
      - data/${item}/transcripts_text_only.jsonl
      - llm_cache/${item}/text_only:
          persist: true
      - reports/domains/${item}/text_only.json:
          cache: false


  dataset:
    foreach: ${domain_names}
    do:
      cmd: python stages/dataset.py --domain ${item}
      deps:
      - data/code/dataset.json
      - data/${item}/prompts.parquet
      - data/${item}/detections.parquet
      - data/${item}/refined.parquet
      - data/${item}/text_only.parquet
      params:
      - variants
      - domains.${item}.name
      - domains.${item}.scenario
      - domains.${item}.vocabulary
      - domains.${item}.max_objects
      - domains.${item}.rules
      - domains.${item}.orientation_rules
      - domains.${item}.sizes
      - domains.${item}.handedness
      - domains.${item}.stacking
      - domains.${item}.workspace
      outs:
      - data/${item}/dataset
      - data/joint/${item}.parquet
      - data/joint/${item}.json
      - reports/domains/${item}/dataset.json:
          cache: false


  train:
    foreach: ${domain_names}
    do:
      cmd: python stages/train.py --domain ${item}
      deps:
      - data/code/train.json
      - data/${item}/dataset
      params:
      - model
      - train
      - domains.${item}.name
      - domains.${item}.vocabulary
      - domains.${item}.max_objects
      - domains.${item}.stacking
      - domains.${item}.workspace
      - seeds
      - ablation_seed_count
      outs:
      - models/${item}
      - reports/domains/${item}/train:
          cache: false
      plots:
      - reports/domains/${item}/loss:
          cache: false
          x: step
          y: val_loss


  # One model for many functions (issue 32): trained once on every domain's share of data/joint/
  # (stage dataset writes it), and, for each held-out domain, once without it.
  joint:
    cmd: python stages/joint.py
    deps:
    - data/code/joint.json
    - data/joint
    params:
    - model
    - train
    - joint
    - domain_names
    - seeds
    outs:
    - models/joint
    - reports/joint/train:
        cache: false
    plots:
    - reports/joint/loss:
        cache: false
        x: step
        y: val_loss


  baselines:
    foreach: ${domain_names}
    do:
      cmd: python stages/baselines.py --domain ${item}
      deps:
      - data/code/baselines.json
      - conf/vlm/conventions
      - benchmarks
      - data/${item}/dataset
      params:
      - eval.num_samples
      - eval.dallebot
      - eval.rand_no_coll
      - eval.workers
      - eval.benchmark_scenes
      - vlm
      - detector
      - domains.${item}.name
      - domains.${item}.scenario
      - domains.${item}.handedness
      - domains.${item}.vocabulary
      - domains.${item}.workspace
      - domains.${item}.max_objects
      - domains.${item}.rules
      - domains.${item}.stacking
      - domains.${item}.prompt
      - seeds
      outs:
      - data/${item}/baselines


  evaluate:
    foreach: ${domain_names}
    do:
      cmd: python stages/evaluate.py --domain ${item}
      deps:
      - data/code/evaluate.json
      - benchmarks
      - data/${item}/dataset
      # models/ whole: the domain's own, the joint models, and, for a held-out domain, the model of
      # its mirror domain (the same scenario, the other hand), whose goals mirrored are a reference
      - models
      - data/${item}/baselines
      params:
      - joint
      - domain_names
      - eval.num_samples
      - eval.rand_no_coll
      - eval.workers
      - eval.benchmark_scenes
      - sampler
      - domains.${item}.name
      - domains.${item}.scenario
      - domains.${item}.handedness
      - domains.${item}.vocabulary
      - domains.${item}.workspace
      - domains.${item}.max_objects
      - domains.${item}.rules
      - domains.${item}.stacking
      - domains.${item}.prompt
      - seeds
      - ablation_seed_count
      outs:
      - data/${item}/eval
      - reports/domains/${item}/eval:
          cache: false


  compare:
    foreach: ${domain_names}
    do:
      cmd: python stages/compare.py --domain ${item}
      deps:
      - data/code/compare.json
      - benchmarks
      - data/${item}/dataset
      - data/${item}/eval
      - reports/domains/${item}/eval
      params:
      - seeds
      - eval.num_samples
      - eval.workers
      - eval.kl
      - eval.gallery_scenes
      - eval.benchmark_scenes
      - domains.${item}.name
      - domains.${item}.title
      - domains.${item}.kl_pairs
      - domains.${item}.workspace
      - domains.${item}.vocabulary
      - domains.${item}.handedness
      - domains.${item}.rules
      - domains.${item}.stacking
      - domains.${item}.max_objects
      outs:
      - reports/domains/${item}/figures:
          cache: false
      - reports/domains/${item}/metrics.json:
          cache: false


  execute:
    foreach: ${domain_names}
    do:
      cmd: python stages/execute.py --domain ${item}
      deps:
      - data/code/execute.json
      - data/${item}/dataset
      - models/${item}/full
      params:
      - seed
      - seeds
      - sim
      - sampler
      - domains.${item}.name
      - domains.${item}.vocabulary
      - domains.${item}.required
      - domains.${item}.optional
      - domains.${item}.companions
      - domains.${item}.max_objects
      - domains.${item}.handedness
      - domains.${item}.rules
      - domains.${item}.stacking
      - domains.${item}.workspace
      outs:
      - reports/domains/${item}/execution:
          cache: false
      - reports/domains/${item}/execution.json:
          cache: false


  report:
    cmd: python stages/report.py
    params:
    - domain_names
    - seeds
    - eval.num_samples
    - eval.dallebot
    - eval.gallery_scenes
    - sampler
    - vlm.errors
    - sim.arm.scale
    - sim.success_tolerance
    - sim.success_yaw_tolerance_deg
    deps:
    - data/code/report.json
    - reports/domains
    - reports/joint
    - reports/studies
    outs:
    - reports/README.md:
        cache: false
    - reports/coverage.png:
        cache: false
    - reports/scaling.png:
        cache: false
    - reports/error_rates.png:
        cache: false
    - README.md:
        cache: false
        persist: true
    metrics:
    - reports/headline.json:
        cache: false
