# The LVDiffusor chain (DESIGN.md section 1), run per domain. Stages read params.yaml.
# Code deps are each stage's import closure and params are the keys it reads (tests/test_declarations.py).
stages:
  prompts:
    foreach: ${domain_names}
    do:
      cmd: python stages/prompts.py --domain ${item}
      deps:
      - stages/prompts.py
      - src/lvdiffusor/__init__.py
      - src/lvdiffusor/config.py
      - src/lvdiffusor/data.py
      - src/lvdiffusor/domains.py
      - src/lvdiffusor/errors.py
      - src/lvdiffusor/geometry.py
      - src/lvdiffusor/io.py
      - src/lvdiffusor/jobs/__init__.py
      - src/lvdiffusor/jobs/pipeline.py
      - src/lvdiffusor/jobs/prompts.py
      - src/lvdiffusor/jobs/tracking.py
      - src/lvdiffusor/names.py
      - src/lvdiffusor/paths.py
      - src/lvdiffusor/prompting.py
      - src/lvdiffusor/redact.py
      - src/lvdiffusor/scene.py
      - src/lvdiffusor/workers.py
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
      - stages/imagine.py
      - src/lvdiffusor/__init__.py
      - src/lvdiffusor/config.py
      - src/lvdiffusor/data.py
      - src/lvdiffusor/domains.py
      - src/lvdiffusor/errors.py
      - src/lvdiffusor/geometry.py
      - src/lvdiffusor/io.py
      - src/lvdiffusor/jobs/__init__.py
      - src/lvdiffusor/jobs/imagine.py
      - src/lvdiffusor/jobs/pipeline.py
      - src/lvdiffusor/jobs/sharding.py
      - src/lvdiffusor/jobs/tracking.py
      - src/lvdiffusor/names.py
      - src/lvdiffusor/paths.py
      - src/lvdiffusor/prompting.py
      - src/lvdiffusor/redact.py
      - src/lvdiffusor/scene.py
      - src/lvdiffusor/vlm/__init__.py
      - src/lvdiffusor/vlm/base.py
      - src/lvdiffusor/vlm/config.py
      - src/lvdiffusor/vlm/draw.py
      - src/lvdiffusor/vlm/layout_prior.py
      - src/lvdiffusor/vlm/procedural.py
      - src/lvdiffusor/vlm/sdxl.py
      - src/lvdiffusor/workers.py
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
      - stages/detect.py
      - src/lvdiffusor/__init__.py
      - src/lvdiffusor/config.py
      - src/lvdiffusor/data.py
      - src/lvdiffusor/detect/__init__.py
      - src/lvdiffusor/detect/base.py
      - src/lvdiffusor/detect/blobs.py
      - src/lvdiffusor/detect/config.py
      - src/lvdiffusor/detect/grounding_dino.py
      - src/lvdiffusor/detect/labels.py
      - src/lvdiffusor/detect/metrics.py
      - src/lvdiffusor/detect/nms.py
      - src/lvdiffusor/detect/overlay.py
      - src/lvdiffusor/detect/pixels.py
      - src/lvdiffusor/detect/sizes.py
      - src/lvdiffusor/domains.py
      - src/lvdiffusor/errors.py
      - src/lvdiffusor/geometry.py
      - src/lvdiffusor/io.py
      - src/lvdiffusor/jobs/__init__.py
      - src/lvdiffusor/jobs/detect.py
      - src/lvdiffusor/jobs/pipeline.py
      - src/lvdiffusor/jobs/sharding.py
      - src/lvdiffusor/jobs/tracking.py
      - src/lvdiffusor/names.py
      - src/lvdiffusor/paths.py
      - src/lvdiffusor/redact.py
      - src/lvdiffusor/scene.py
      - src/lvdiffusor/workers.py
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
      - stages/refine.py
      - src/lvdiffusor/__init__.py
      - src/lvdiffusor/config.py
      - src/lvdiffusor/data.py
      - src/lvdiffusor/domains.py
      - src/lvdiffusor/errors.py
      - src/lvdiffusor/functional.py
      - src/lvdiffusor/geometry.py
      - src/lvdiffusor/io.py
      - src/lvdiffusor/jobs/__init__.py
      - src/lvdiffusor/jobs/pipeline.py
      - src/lvdiffusor/jobs/refine.py
      - src/lvdiffusor/jobs/tracking.py
      - src/lvdiffusor/llm/__init__.py
      - src/lvdiffusor/llm/backend.py
      - src/lvdiffusor/llm/batch.py
      - src/lvdiffusor/llm/cache.py
      - src/lvdiffusor/llm/client.py
      - src/lvdiffusor/llm/config.py
      - src/lvdiffusor/llm/examples.py
      - src/lvdiffusor/llm/protocol.py
      - src/lvdiffusor/llm/refine.py
      - src/lvdiffusor/llm/rules.py
      - src/lvdiffusor/llm/server.py
      - src/lvdiffusor/names.py
      - src/lvdiffusor/paths.py
      - src/lvdiffusor/placement.py
      - src/lvdiffusor/prompting.py
      - src/lvdiffusor/redact.py
      - src/lvdiffusor/scene.py
      - src/lvdiffusor/workers.py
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
      - stages/imagine_text_only.py
      - src/lvdiffusor/__init__.py
      - src/lvdiffusor/config.py
      - src/lvdiffusor/data.py
      - src/lvdiffusor/domains.py
      - src/lvdiffusor/errors.py
      - src/lvdiffusor/functional.py
      - src/lvdiffusor/geometry.py
      - src/lvdiffusor/io.py
      - src/lvdiffusor/jobs/__init__.py
      - src/lvdiffusor/jobs/imagine_text_only.py
      - src/lvdiffusor/jobs/pipeline.py
      - src/lvdiffusor/jobs/tracking.py
      - src/lvdiffusor/llm/__init__.py
      - src/lvdiffusor/llm/backend.py
      - src/lvdiffusor/llm/batch.py
      - src/lvdiffusor/llm/cache.py
      - src/lvdiffusor/llm/client.py
      - src/lvdiffusor/llm/config.py
      - src/lvdiffusor/llm/examples.py
      - src/lvdiffusor/llm/protocol.py
      - src/lvdiffusor/llm/refine.py
      - src/lvdiffusor/llm/rules.py
      - src/lvdiffusor/llm/server.py
      - src/lvdiffusor/names.py
      - src/lvdiffusor/paths.py
      - src/lvdiffusor/placement.py
      - src/lvdiffusor/prompting.py
      - src/lvdiffusor/redact.py
      - src/lvdiffusor/scene.py
      - src/lvdiffusor/workers.py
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
      - stages/dataset.py
      - src/lvdiffusor/__init__.py
      - src/lvdiffusor/config.py
      - src/lvdiffusor/data.py
      - src/lvdiffusor/dataset_variants.py
      - src/lvdiffusor/domains.py
      - src/lvdiffusor/errors.py
      - src/lvdiffusor/functional.py
      - src/lvdiffusor/geometry.py
      - src/lvdiffusor/io.py
      - src/lvdiffusor/jobs/__init__.py
      - src/lvdiffusor/jobs/dataset.py
      - src/lvdiffusor/jobs/pipeline.py
      - src/lvdiffusor/jobs/tracking.py
      - src/lvdiffusor/names.py
      - src/lvdiffusor/paths.py
      - src/lvdiffusor/redact.py
      - src/lvdiffusor/scene.py
      - src/lvdiffusor/workers.py
      - data/${item}/prompts.parquet
      - data/${item}/detections.parquet
      - data/${item}/refined.parquet
      - data/${item}/text_only.parquet
      params:
      - variants
      - domains.${item}.name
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
      - reports/domains/${item}/dataset.json:
          cache: false


  train:
    foreach: ${domain_names}
    do:
      cmd: python stages/train.py --domain ${item}
      deps:
      - stages/train.py
      - src/lvdiffusor/__init__.py
      - src/lvdiffusor/config.py
      - src/lvdiffusor/data.py
      - src/lvdiffusor/dataset_variants.py
      - src/lvdiffusor/diffusion/__init__.py
      - src/lvdiffusor/diffusion/batching.py
      - src/lvdiffusor/diffusion/config.py
      - src/lvdiffusor/diffusion/loss.py
      - src/lvdiffusor/diffusion/model.py
      - src/lvdiffusor/diffusion/score_net.py
      - src/lvdiffusor/diffusion/sde.py
      - src/lvdiffusor/diffusion/train.py
      - src/lvdiffusor/domains.py
      - src/lvdiffusor/errors.py
      - src/lvdiffusor/functional.py
      - src/lvdiffusor/geometry.py
      - src/lvdiffusor/io.py
      - src/lvdiffusor/jobs/__init__.py
      - src/lvdiffusor/jobs/pipeline.py
      - src/lvdiffusor/jobs/tracking.py
      - src/lvdiffusor/jobs/train.py
      - src/lvdiffusor/lazy.py
      - src/lvdiffusor/names.py
      - src/lvdiffusor/paths.py
      - src/lvdiffusor/redact.py
      - src/lvdiffusor/scene.py
      - src/lvdiffusor/workers.py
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


  baselines:
    foreach: ${domain_names}
    do:
      cmd: python stages/baselines.py --domain ${item}
      deps:
      - stages/baselines.py
      - src/lvdiffusor/__init__.py
      - src/lvdiffusor/config.py
      - src/lvdiffusor/data.py
      - src/lvdiffusor/dataset_variants.py
      - src/lvdiffusor/detect/__init__.py
      - src/lvdiffusor/detect/base.py
      - src/lvdiffusor/detect/blobs.py
      - src/lvdiffusor/detect/config.py
      - src/lvdiffusor/detect/grounding_dino.py
      - src/lvdiffusor/detect/labels.py
      - src/lvdiffusor/detect/metrics.py
      - src/lvdiffusor/detect/nms.py
      - src/lvdiffusor/detect/overlay.py
      - src/lvdiffusor/detect/pixels.py
      - src/lvdiffusor/detect/sizes.py
      - src/lvdiffusor/domains.py
      - src/lvdiffusor/errors.py
      - src/lvdiffusor/evaluation/__init__.py
      - src/lvdiffusor/evaluation/baselines.py
      - src/lvdiffusor/evaluation/benchmark.py
      - src/lvdiffusor/evaluation/config.py
      - src/lvdiffusor/evaluation/metrics.py
      - src/lvdiffusor/evaluation/model_free.py
      - src/lvdiffusor/evaluation/scoring.py
      - src/lvdiffusor/evaluation/testset.py
      - src/lvdiffusor/functional.py
      - src/lvdiffusor/geometry.py
      - src/lvdiffusor/io.py
      - src/lvdiffusor/jobs/__init__.py
      - src/lvdiffusor/jobs/baselines.py
      - src/lvdiffusor/jobs/pipeline.py
      - src/lvdiffusor/jobs/stored.py
      - src/lvdiffusor/jobs/testsets.py
      - src/lvdiffusor/jobs/tracking.py
      - src/lvdiffusor/lazy.py
      - src/lvdiffusor/names.py
      - src/lvdiffusor/paths.py
      - src/lvdiffusor/prompting.py
      - src/lvdiffusor/redact.py
      - src/lvdiffusor/scene.py
      - src/lvdiffusor/scenefile.py
      - src/lvdiffusor/vlm/__init__.py
      - src/lvdiffusor/vlm/base.py
      - src/lvdiffusor/vlm/config.py
      - src/lvdiffusor/vlm/draw.py
      - src/lvdiffusor/vlm/layout_prior.py
      - src/lvdiffusor/vlm/procedural.py
      - src/lvdiffusor/vlm/sdxl.py
      - src/lvdiffusor/workers.py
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
      - stages/evaluate.py
      - src/lvdiffusor/__init__.py
      - src/lvdiffusor/config.py
      - src/lvdiffusor/data.py
      - src/lvdiffusor/dataset_variants.py
      - src/lvdiffusor/diffusion/__init__.py
      - src/lvdiffusor/diffusion/batching.py
      - src/lvdiffusor/diffusion/config.py
      - src/lvdiffusor/diffusion/goals.py
      - src/lvdiffusor/diffusion/guidance.py
      - src/lvdiffusor/diffusion/model.py
      - src/lvdiffusor/diffusion/repulsion.py
      - src/lvdiffusor/diffusion/sampler_config.py
      - src/lvdiffusor/diffusion/samplers.py
      - src/lvdiffusor/diffusion/score_net.py
      - src/lvdiffusor/diffusion/sde.py
      - src/lvdiffusor/domains.py
      - src/lvdiffusor/errors.py
      - src/lvdiffusor/evaluation/__init__.py
      - src/lvdiffusor/evaluation/baselines.py
      - src/lvdiffusor/evaluation/benchmark.py
      - src/lvdiffusor/evaluation/config.py
      - src/lvdiffusor/evaluation/lineup.py
      - src/lvdiffusor/evaluation/lookup.py
      - src/lvdiffusor/evaluation/methods.py
      - src/lvdiffusor/evaluation/metrics.py
      - src/lvdiffusor/evaluation/model_free.py
      - src/lvdiffusor/evaluation/scoring.py
      - src/lvdiffusor/evaluation/testset.py
      - src/lvdiffusor/functional.py
      - src/lvdiffusor/geometry.py
      - src/lvdiffusor/io.py
      - src/lvdiffusor/jobs/__init__.py
      - src/lvdiffusor/jobs/evaluate.py
      - src/lvdiffusor/jobs/pipeline.py
      - src/lvdiffusor/jobs/stored.py
      - src/lvdiffusor/jobs/testsets.py
      - src/lvdiffusor/jobs/tracking.py
      - src/lvdiffusor/lazy.py
      - src/lvdiffusor/names.py
      - src/lvdiffusor/paths.py
      - src/lvdiffusor/prompting.py
      - src/lvdiffusor/redact.py
      - src/lvdiffusor/scene.py
      - src/lvdiffusor/scenefile.py
      - src/lvdiffusor/workers.py
      - benchmarks
      - data/${item}/dataset
      - models/${item}
      - data/${item}/baselines
      params:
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
      - stages/compare.py
      - src/lvdiffusor/__init__.py
      - src/lvdiffusor/config.py
      - src/lvdiffusor/data.py
      - src/lvdiffusor/dataset_variants.py
      - src/lvdiffusor/domains.py
      - src/lvdiffusor/errors.py
      - src/lvdiffusor/evaluation/__init__.py
      - src/lvdiffusor/evaluation/aggregate.py
      - src/lvdiffusor/evaluation/baselines.py
      - src/lvdiffusor/evaluation/benchmark.py
      - src/lvdiffusor/evaluation/config.py
      - src/lvdiffusor/evaluation/metrics.py
      - src/lvdiffusor/evaluation/model_free.py
      - src/lvdiffusor/evaluation/scoring.py
      - src/lvdiffusor/evaluation/testset.py
      - src/lvdiffusor/evaluation/treatment.py
      - src/lvdiffusor/functional.py
      - src/lvdiffusor/geometry.py
      - src/lvdiffusor/io.py
      - src/lvdiffusor/jobs/__init__.py
      - src/lvdiffusor/jobs/compare.py
      - src/lvdiffusor/jobs/pipeline.py
      - src/lvdiffusor/jobs/testsets.py
      - src/lvdiffusor/jobs/tracking.py
      - src/lvdiffusor/lazy.py
      - src/lvdiffusor/names.py
      - src/lvdiffusor/paths.py
      - src/lvdiffusor/placement.py
      - src/lvdiffusor/prompting.py
      - src/lvdiffusor/redact.py
      - src/lvdiffusor/render.py
      - src/lvdiffusor/reporting/__init__.py
      - src/lvdiffusor/reporting/figures.py
      - src/lvdiffusor/reporting/tables.py
      - src/lvdiffusor/scene.py
      - src/lvdiffusor/scenefile.py
      - src/lvdiffusor/sim/__init__.py
      - src/lvdiffusor/sim/arm.py
      - src/lvdiffusor/sim/arrange.py
      - src/lvdiffusor/sim/config.py
      - src/lvdiffusor/sim/episode.py
      - src/lvdiffusor/sim/goal_repair.py
      - src/lvdiffusor/sim/metrics.py
      - src/lvdiffusor/sim/planner.py
      - src/lvdiffusor/sim/render.py
      - src/lvdiffusor/sim/suction.py
      - src/lvdiffusor/sim/world.py
      - src/lvdiffusor/workers.py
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
      - stages/execute.py
      - src/lvdiffusor/__init__.py
      - src/lvdiffusor/config.py
      - src/lvdiffusor/data.py
      - src/lvdiffusor/dataset_variants.py
      - src/lvdiffusor/diffusion/__init__.py
      - src/lvdiffusor/diffusion/batching.py
      - src/lvdiffusor/diffusion/config.py
      - src/lvdiffusor/diffusion/goals.py
      - src/lvdiffusor/diffusion/guidance.py
      - src/lvdiffusor/diffusion/model.py
      - src/lvdiffusor/diffusion/repulsion.py
      - src/lvdiffusor/diffusion/sampler_config.py
      - src/lvdiffusor/diffusion/samplers.py
      - src/lvdiffusor/diffusion/score_net.py
      - src/lvdiffusor/diffusion/sde.py
      - src/lvdiffusor/domains.py
      - src/lvdiffusor/errors.py
      - src/lvdiffusor/functional.py
      - src/lvdiffusor/geometry.py
      - src/lvdiffusor/io.py
      - src/lvdiffusor/jobs/__init__.py
      - src/lvdiffusor/jobs/execute.py
      - src/lvdiffusor/jobs/pipeline.py
      - src/lvdiffusor/jobs/tracking.py
      - src/lvdiffusor/lazy.py
      - src/lvdiffusor/names.py
      - src/lvdiffusor/paths.py
      - src/lvdiffusor/placement.py
      - src/lvdiffusor/redact.py
      - src/lvdiffusor/scene.py
      - src/lvdiffusor/sim/__init__.py
      - src/lvdiffusor/sim/arm.py
      - src/lvdiffusor/sim/arrange.py
      - src/lvdiffusor/sim/config.py
      - src/lvdiffusor/sim/episode.py
      - src/lvdiffusor/sim/goal_repair.py
      - src/lvdiffusor/sim/metrics.py
      - src/lvdiffusor/sim/planner.py
      - src/lvdiffusor/sim/render.py
      - src/lvdiffusor/sim/suction.py
      - src/lvdiffusor/sim/world.py
      - src/lvdiffusor/workers.py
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
    deps:
    - stages/report.py
    - src/lvdiffusor/__init__.py
    - src/lvdiffusor/config.py
    - src/lvdiffusor/data.py
    - src/lvdiffusor/dataset_variants.py
    - src/lvdiffusor/domains.py
    - src/lvdiffusor/errors.py
    - src/lvdiffusor/evaluation/__init__.py
    - src/lvdiffusor/evaluation/aggregate.py
    - src/lvdiffusor/evaluation/baselines.py
    - src/lvdiffusor/evaluation/config.py
    - src/lvdiffusor/evaluation/metrics.py
    - src/lvdiffusor/evaluation/model_free.py
    - src/lvdiffusor/evaluation/scoring.py
    - src/lvdiffusor/functional.py
    - src/lvdiffusor/geometry.py
    - src/lvdiffusor/io.py
    - src/lvdiffusor/jobs/__init__.py
    - src/lvdiffusor/jobs/pipeline.py
    - src/lvdiffusor/jobs/report.py
    - src/lvdiffusor/jobs/tracking.py
    - src/lvdiffusor/lazy.py
    - src/lvdiffusor/names.py
    - src/lvdiffusor/paths.py
    - src/lvdiffusor/prompting.py
    - src/lvdiffusor/redact.py
    - src/lvdiffusor/render.py
    - src/lvdiffusor/reporting/__init__.py
    - src/lvdiffusor/reporting/claims.py
    - src/lvdiffusor/reporting/decisions.py
    - src/lvdiffusor/reporting/figures.py
    - src/lvdiffusor/reporting/refinement.py
    - src/lvdiffusor/reporting/report.py
    - src/lvdiffusor/reporting/studies.py
    - src/lvdiffusor/reporting/tables.py
    - src/lvdiffusor/scene.py
    - src/lvdiffusor/workers.py
    - reports/domains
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
