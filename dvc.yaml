# The LVDiffusor chain (DESIGN.md section 1), run per domain. Stages read params.yaml.
stages:
  prompts:
    foreach: ${domain_names}
    do:
      cmd: python stages/prompts.py --domain ${item}
      deps:
        - stages/prompts.py
        - src/lvdiffusor/prompting.py
        - src/lvdiffusor/data.py
      params:
        - seed
        - domains.${item}
      outs:
        - data/${item}/prompts.parquet

  imagine:
    foreach: ${domain_names}
    do:
      cmd: python stages/imagine.py --domain ${item}
      deps:
        - stages/imagine.py
        - src/lvdiffusor/vlm
        - src/lvdiffusor/prompting.py
        - data/${item}/prompts.parquet
      params:
        - vlm
        - domains.${item}
      outs:
        - data/${item}/images
        - data/${item}/vlm_truth.parquet
      metrics:
        - reports/${item}/imagine.json:
            cache: false

  detect:
    foreach: ${domain_names}
    do:
      cmd: python stages/detect.py --domain ${item}
      deps:
        - stages/detect.py
        - src/lvdiffusor/detect
        - data/${item}/images
        - data/${item}/prompts.parquet
        - data/${item}/vlm_truth.parquet
      params:
        - detector
        - domains.${item}
      outs:
        - data/${item}/detections.parquet
        - reports/${item}/detections_overlay.png:
            cache: false
      metrics:
        - reports/${item}/detect.json:
            cache: false

  refine:
    foreach: ${domain_names}
    do:
      cmd: python stages/refine.py --domain ${item}
      deps:
        - stages/refine.py
        - src/lvdiffusor/llm
        - src/lvdiffusor/functional.py
        - src/lvdiffusor/prompting.py
        - conf/llm/examples
        - data/${item}/detections.parquet
      params:
        - llm
        - domains.${item}
      outs:
        - data/${item}/refined.parquet
        - data/${item}/rejections.parquet
        - data/${item}/transcripts.jsonl
        - llm_cache/${item}/refine:
            persist: true
      metrics:
        - reports/${item}/refine.json:
            cache: false

  imagine_text_only:
    foreach: ${domain_names}
    do:
      cmd: python stages/imagine_text_only.py --domain ${item}
      deps:
        - stages/imagine_text_only.py
        - src/lvdiffusor/llm
        - src/lvdiffusor/functional.py
        - src/lvdiffusor/prompting.py
        - conf/llm/examples
        - data/${item}/prompts.parquet
      params:
        - llm
        - domains.${item}
      outs:
        - data/${item}/text_only.parquet
        - data/${item}/transcripts_text_only.jsonl
        - llm_cache/${item}/text_only:
            persist: true
      metrics:
        - reports/${item}/text_only.json:
            cache: false

  dataset:
    foreach: ${domain_names}
    do:
      cmd: python stages/dataset.py --domain ${item}
      deps:
        - stages/dataset.py
        - src/lvdiffusor/datasets.py
        - src/lvdiffusor/data.py
        - src/lvdiffusor/functional.py
        - src/lvdiffusor/domains.py
        - src/lvdiffusor/scene.py
        - data/${item}/prompts.parquet
        - data/${item}/detections.parquet
        - data/${item}/refined.parquet
        - data/${item}/text_only.parquet
      params:
        - domains.${item}
      outs:
        - data/${item}/dataset
      metrics:
        - reports/${item}/dataset.json:
            cache: false

  train:
    matrix:
      domain: ${domain_names}
      variant: ${variants}
    cmd: python stages/train.py --domain ${item.domain} --variant ${item.variant}
    deps:
      - stages/train.py
      - src/lvdiffusor/diffusion
      - src/lvdiffusor/data.py
      - data/${item.domain}/dataset
    params:
      - seed
      - model
      - train
    outs:
      - models/${item.domain}/${item.variant}.pt
    metrics:
      - reports/${item.domain}/train_${item.variant}.json:
          cache: false
    plots:
      - reports/${item.domain}/loss_${item.variant}.csv:
          cache: false
          x: epoch
          y: val_loss

  evaluate:
    foreach: ${domain_names}
    do:
      cmd: python stages/evaluate.py --domain ${item}
      deps:
        - stages/evaluate.py
        - src/lvdiffusor/evaluation
        - src/lvdiffusor/diffusion
        - src/lvdiffusor/vlm
        - src/lvdiffusor/detect
        - src/lvdiffusor/prompting.py
        - src/lvdiffusor/render.py
        - src/lvdiffusor/functional.py
        - data/${item}/dataset
        - models/${item}/full.pt
        - models/${item}/no_llm.pt
        - models/${item}/no_vlm.pt
      params:
        - seed
        - eval
        - sampler
        - vlm
        - detector
      outs:
        - reports/${item}/figures:
            cache: false
      metrics:
        - reports/${item}/metrics.json:
            cache: false

  execute:
    foreach: ${domain_names}
    do:
      cmd: python stages/execute.py --domain ${item}
      deps:
        - stages/execute.py
        - src/lvdiffusor/sim
        - src/lvdiffusor/diffusion
        - src/lvdiffusor/llm/placement.py
        - data/${item}/dataset
        - models/${item}/full.pt
      params:
        - seed
        - sim
        - sampler
        - domains.${item}
      outs:
        - reports/${item}/execution:
            cache: false
      metrics:
        - reports/${item}/execution.json:
            cache: false

  report:
    cmd: python stages/report.py
    params:
      - eval
      - sampler
      - vlm
      - domain_names
    deps:
      - stages/report.py
      - src/lvdiffusor/evaluation
      - reports/dinner_vanilla/metrics.json
      - reports/dinner_lefthanded/metrics.json
      - reports/office_vanilla/metrics.json
      - reports/office_lefthanded/metrics.json
      - reports/dinner_vanilla/execution.json
      - reports/dinner_lefthanded/execution.json
      - reports/office_vanilla/execution.json
      - reports/office_lefthanded/execution.json
      - reports/dinner_vanilla/dataset.json
      - reports/dinner_lefthanded/dataset.json
      - reports/office_vanilla/dataset.json
      - reports/office_lefthanded/dataset.json
    outs:
      - reports/README.md:
          cache: false
      - reports/coverage.png:
          cache: false
