# Generated from conf/ by `lvd params --write`; edit conf/, not this file.
domains:
  dinner_vanilla:
    scenario: dinner
    workspace:
      width: 0.9
      height: 0.6
    vocabulary:
      plate:
        width:
        - 0.24
        - 0.28
        height:
        - 0.24
        - 0.28
        container: true
        symmetry: full
      bowl:
        width:
        - 0.14
        - 0.18
        height:
        - 0.14
        - 0.18
        container: true
        symmetry: full
      fork:
        width:
        - 0.025
        - 0.032
        height:
        - 0.17
        - 0.2
        symmetry: pi
      knife:
        width:
        - 0.018
        - 0.024
        height:
        - 0.2
        - 0.23
        symmetry: pi
      spoon:
        width:
        - 0.035
        - 0.042
        height:
        - 0.15
        - 0.18
        symmetry: pi
      cup:
        width:
        - 0.1
        - 0.12
        height:
        - 0.075
        - 0.09
        symmetry: none
      glass:
        width:
        - 0.07
        - 0.085
        height:
        - 0.07
        - 0.085
        symmetry: full
      napkin:
        width:
        - 0.12
        - 0.16
        height:
        - 0.15
        - 0.19
        symmetry: pi
      saucer:
        width:
        - 0.13
        - 0.15
        height:
        - 0.13
        - 0.15
        container: true
        symmetry: full
    required:
      plate: 1
      fork: 1
      knife: 1
    optional:
      spoon:
        p: 0.7
        max_count: 1
      glass:
        p: 0.6
        max_count: 1
      napkin:
        p: 0.35
        max_count: 1
      bowl:
        p: 0.2
        max_count: 1
      cup:
        p: 0.3
        max_count: 1
    companions:
      cup: saucer
    stacking:
      cup: saucer
    max_objects: 8
    prompt:
      adjectives:
      - a neatly set
      - an elegant
      - a tidy
      - a well-arranged
      - a cosy
      setting: dinner table place setting
      view: top-down
      functional_layout: right-handed layout
    rules:
    - kind: side
      object: fork
      anchor: plate
      side: non_dominant
    - kind: side
      object: knife
      anchor: plate
      side: dominant
    - kind: side
      object: spoon
      anchor: plate
      side: dominant
    - kind: side
      object: spoon
      anchor: knife
      side: dominant
    - kind: behind
      object: glass
      anchor: knife
    - kind: side
      object: glass
      anchor: plate
      side: dominant
    - kind: side
      object: napkin
      anchor: plate
      side: non_dominant
    - kind: side
      object: napkin
      anchor: fork
      side: non_dominant
    - kind: behind
      object: bowl
      anchor: plate
    - kind: side
      object: saucer
      anchor: plate
      side: dominant
    - kind: side
      object: cup
      anchor: plate
      side: dominant
    - kind: stacked
      object: cup
      anchor: saucer
    orientation_rules:
    - kind: aligned
      object: fork
      tolerance_deg: 10
    - kind: parallel_to
      object: knife
      anchor: fork
      tolerance_deg: 10
    - kind: parallel_to
      object: spoon
      anchor: knife
      tolerance_deg: 10
    - kind: aligned
      object: napkin
      tolerance_deg: 10
    - kind: faces
      object: cup
      side: dominant
      tolerance_deg: 10
    kl_pairs:
    - - plate
      - fork
    - - plate
      - knife
    - - plate
      - spoon
    name: dinner_vanilla
    title: DinnerTable (Vanilla)
    handedness: right
    sizes:
      train: 969
      val: 60
      test: 30
      oversample: 2.2
  dinner_lefthanded:
    scenario: dinner
    workspace:
      width: 0.9
      height: 0.6
    vocabulary:
      plate:
        width:
        - 0.24
        - 0.28
        height:
        - 0.24
        - 0.28
        container: true
        symmetry: full
      bowl:
        width:
        - 0.14
        - 0.18
        height:
        - 0.14
        - 0.18
        container: true
        symmetry: full
      fork:
        width:
        - 0.025
        - 0.032
        height:
        - 0.17
        - 0.2
        symmetry: pi
      knife:
        width:
        - 0.018
        - 0.024
        height:
        - 0.2
        - 0.23
        symmetry: pi
      spoon:
        width:
        - 0.035
        - 0.042
        height:
        - 0.15
        - 0.18
        symmetry: pi
      cup:
        width:
        - 0.1
        - 0.12
        height:
        - 0.075
        - 0.09
        symmetry: none
      glass:
        width:
        - 0.07
        - 0.085
        height:
        - 0.07
        - 0.085
        symmetry: full
      napkin:
        width:
        - 0.12
        - 0.16
        height:
        - 0.15
        - 0.19
        symmetry: pi
      saucer:
        width:
        - 0.13
        - 0.15
        height:
        - 0.13
        - 0.15
        container: true
        symmetry: full
    required:
      plate: 1
      fork: 1
      knife: 1
    optional:
      spoon:
        p: 0.7
        max_count: 1
      glass:
        p: 0.6
        max_count: 1
      napkin:
        p: 0.35
        max_count: 1
      bowl:
        p: 0.2
        max_count: 1
      cup:
        p: 0.3
        max_count: 1
    companions:
      cup: saucer
    stacking:
      cup: saucer
    max_objects: 8
    prompt:
      adjectives:
      - a neatly set
      - an elegant
      - a tidy
      - a well-arranged
      - a cosy
      setting: dinner table place setting
      view: top-down
      functional_layout: left-handed layout
    rules:
    - kind: side
      object: fork
      anchor: plate
      side: non_dominant
    - kind: side
      object: knife
      anchor: plate
      side: dominant
    - kind: side
      object: spoon
      anchor: plate
      side: dominant
    - kind: side
      object: spoon
      anchor: knife
      side: dominant
    - kind: behind
      object: glass
      anchor: knife
    - kind: side
      object: glass
      anchor: plate
      side: dominant
    - kind: side
      object: napkin
      anchor: plate
      side: non_dominant
    - kind: side
      object: napkin
      anchor: fork
      side: non_dominant
    - kind: behind
      object: bowl
      anchor: plate
    - kind: side
      object: saucer
      anchor: plate
      side: dominant
    - kind: side
      object: cup
      anchor: plate
      side: dominant
    - kind: stacked
      object: cup
      anchor: saucer
    orientation_rules:
    - kind: aligned
      object: fork
      tolerance_deg: 10
    - kind: parallel_to
      object: knife
      anchor: fork
      tolerance_deg: 10
    - kind: parallel_to
      object: spoon
      anchor: knife
      tolerance_deg: 10
    - kind: aligned
      object: napkin
      tolerance_deg: 10
    - kind: faces
      object: cup
      side: dominant
      tolerance_deg: 10
    kl_pairs:
    - - plate
      - fork
    - - plate
      - knife
    - - plate
      - spoon
    name: dinner_lefthanded
    title: DinnerTable (Left-handed)
    handedness: left
    sizes:
      train: 396
      val: 16
      test: 30
      oversample: 2.2
  office_vanilla:
    scenario: office
    workspace:
      width: 1.4
      height: 0.8
    vocabulary:
      monitor:
        width:
        - 0.5
        - 0.6
        height:
        - 0.18
        - 0.24
        symmetry: pi
      keyboard:
        width:
        - 0.4
        - 0.45
        height:
        - 0.13
        - 0.16
        symmetry: pi
      mouse:
        width:
        - 0.06
        - 0.07
        height:
        - 0.1
        - 0.12
        symmetry: pi
      laptop:
        width:
        - 0.3
        - 0.35
        height:
        - 0.21
        - 0.24
        symmetry: pi
      mug:
        width:
        - 0.1
        - 0.12
        height:
        - 0.08
        - 0.095
        symmetry: none
      notebook:
        width:
        - 0.15
        - 0.21
        height:
        - 0.21
        - 0.28
        symmetry: pi
      pen:
        width:
        - 0.012
        - 0.016
        height:
        - 0.13
        - 0.15
        symmetry: pi
      phone:
        width:
        - 0.07
        - 0.08
        height:
        - 0.14
        - 0.16
        symmetry: pi
      lamp:
        width:
        - 0.15
        - 0.19
        height:
        - 0.15
        - 0.19
        symmetry: full
      book:
        width:
        - 0.15
        - 0.19
        height:
        - 0.22
        - 0.26
        symmetry: pi
    required:
      monitor: 1
      keyboard: 1
      mouse: 1
    optional:
      mug:
        p: 0.6
        max_count: 1
      notebook:
        p: 0.45
        max_count: 1
      pen:
        p: 0.4
        max_count: 2
      phone:
        p: 0.4
        max_count: 1
      lamp:
        p: 0.3
        max_count: 1
      book:
        p: 0.3
        max_count: 2
      laptop:
        p: 0.15
        max_count: 1
    companions: {}
    stacking: {}
    max_objects: 9
    prompt:
      adjectives:
      - a tidy
      - an organised
      - a minimalist
      - a well-arranged
      - a clean
      setting: office desk
      view: top-down
      functional_layout: right-handed layout
    rules:
    - kind: behind
      object: monitor
      anchor: keyboard
    - kind: side
      object: mouse
      anchor: keyboard
      side: dominant
    - kind: side
      object: mug
      anchor: keyboard
      side: dominant
    - kind: side
      object: pen
      anchor: keyboard
      side: dominant
    - kind: side
      object: notebook
      anchor: keyboard
      side: non_dominant
    - kind: side
      object: phone
      anchor: keyboard
      side: non_dominant
    - kind: side
      object: lamp
      anchor: keyboard
      side: non_dominant
    - kind: side
      object: book
      anchor: keyboard
      side: non_dominant
    - kind: side
      object: laptop
      anchor: keyboard
      side: non_dominant
    orientation_rules:
    - kind: aligned
      object: keyboard
      tolerance_deg: 10
    - kind: aligned
      object: monitor
      tolerance_deg: 10
    - kind: aligned
      object: laptop
      tolerance_deg: 10
    - kind: aligned
      object: mouse
      tolerance_deg: 10
    - kind: faces
      object: mug
      side: dominant
      tolerance_deg: 10
    kl_pairs:
    - - keyboard
      - mouse
    - - keyboard
      - mug
    - - monitor
      - keyboard
    name: office_vanilla
    title: OfficeDesk (Vanilla)
    handedness: right
    sizes:
      train: 495
      val: 20
      test: 30
      oversample: 1.6
  office_lefthanded:
    scenario: office
    workspace:
      width: 1.4
      height: 0.8
    vocabulary:
      monitor:
        width:
        - 0.5
        - 0.6
        height:
        - 0.18
        - 0.24
        symmetry: pi
      keyboard:
        width:
        - 0.4
        - 0.45
        height:
        - 0.13
        - 0.16
        symmetry: pi
      mouse:
        width:
        - 0.06
        - 0.07
        height:
        - 0.1
        - 0.12
        symmetry: pi
      laptop:
        width:
        - 0.3
        - 0.35
        height:
        - 0.21
        - 0.24
        symmetry: pi
      mug:
        width:
        - 0.1
        - 0.12
        height:
        - 0.08
        - 0.095
        symmetry: none
      notebook:
        width:
        - 0.15
        - 0.21
        height:
        - 0.21
        - 0.28
        symmetry: pi
      pen:
        width:
        - 0.012
        - 0.016
        height:
        - 0.13
        - 0.15
        symmetry: pi
      phone:
        width:
        - 0.07
        - 0.08
        height:
        - 0.14
        - 0.16
        symmetry: pi
      lamp:
        width:
        - 0.15
        - 0.19
        height:
        - 0.15
        - 0.19
        symmetry: full
      book:
        width:
        - 0.15
        - 0.19
        height:
        - 0.22
        - 0.26
        symmetry: pi
    required:
      monitor: 1
      keyboard: 1
      mouse: 1
    optional:
      mug:
        p: 0.6
        max_count: 1
      notebook:
        p: 0.45
        max_count: 1
      pen:
        p: 0.4
        max_count: 2
      phone:
        p: 0.4
        max_count: 1
      lamp:
        p: 0.3
        max_count: 1
      book:
        p: 0.3
        max_count: 2
      laptop:
        p: 0.15
        max_count: 1
    companions: {}
    stacking: {}
    max_objects: 9
    prompt:
      adjectives:
      - a tidy
      - an organised
      - a minimalist
      - a well-arranged
      - a clean
      setting: office desk
      view: top-down
      functional_layout: left-handed layout
    rules:
    - kind: behind
      object: monitor
      anchor: keyboard
    - kind: side
      object: mouse
      anchor: keyboard
      side: dominant
    - kind: side
      object: mug
      anchor: keyboard
      side: dominant
    - kind: side
      object: pen
      anchor: keyboard
      side: dominant
    - kind: side
      object: notebook
      anchor: keyboard
      side: non_dominant
    - kind: side
      object: phone
      anchor: keyboard
      side: non_dominant
    - kind: side
      object: lamp
      anchor: keyboard
      side: non_dominant
    - kind: side
      object: book
      anchor: keyboard
      side: non_dominant
    - kind: side
      object: laptop
      anchor: keyboard
      side: non_dominant
    orientation_rules:
    - kind: aligned
      object: keyboard
      tolerance_deg: 10
    - kind: aligned
      object: monitor
      tolerance_deg: 10
    - kind: aligned
      object: laptop
      tolerance_deg: 10
    - kind: aligned
      object: mouse
      tolerance_deg: 10
    - kind: faces
      object: mug
      side: dominant
      tolerance_deg: 10
    kl_pairs:
    - - keyboard
      - mouse
    - - keyboard
      - mug
    - - monitor
      - keyboard
    name: office_lefthanded
    title: OfficeDesk (Left-handed)
    handedness: left
    sizes:
      train: 483
      val: 20
      test: 30
      oversample: 1.6
vlm:
  _target_: lvdiffusor.vlm.procedural.ProceduralVlm
  name: procedural
  orientations: true
  pixels_per_metre: 400
  noise_sigma: 3.0
  batch_size: 16
  errors:
    missing_object: 0.08
    duplicate_object: 0.1
    unexpected_object: 0.15
    ignore_handedness: 0.8
    sloppy: 0.35
    jitter: 0.02
    sloppy_scatter: 0.08
    askew: 0.05
    askew_deg:
    - 12
    - 40
  conventions: conf/vlm/conventions/photos.yaml
detector:
  _target_: lvdiffusor.detect.pixels.PixelDetector
  name: pixels
  chroma_threshold: 0.09
  bright_threshold: 0.2
  dark_threshold: 0.45
  min_area_m2: 0.0006
  column_gap_m: 0.012
  split_misfit: 0.12
  good_fit: 0.03
  atypical: 1.0
  max_misfit: 0.45
  size_scale: 0.05
  min_confidence: 0.3
  turn_min_deg: 3.0
  turn_min_gain: 0.15
  border_px: 2.0
  prototypes: null
llm:
  _target_: lvdiffusor.llm.rules.RulesBackend.from_config
  name: rules
  temperature: 0.7
  seed: 0
  max_reasks: 2
  cache: replay_or_call
  examples: conf/llm/examples
  workers: 0
model:
  name: graph_score
  hidden: 128
  category_embedding: 16
  time_embedding: 64
  fourier_scale: 16.0
  sigma_data: 0.5
  layers: 2
  attention_heads: 0
  orientation: embedded
  sigma_min: 0.01
  sigma_max: 5.0
  eps: 0.001
train:
  lr: 0.0016
  batch_size: 64
  batching: random
  steps: 2000
  epochs: 2000
  patience_steps: 0
  warmup_steps: 200
  lr_schedule: cosine
  grad_clip: 1.0
  sigma_sampling: log_uniform
  log_sigma_mean: -1.2
  log_sigma_std: 1.2
  ema_decay: 0.996
  val_every_steps: 250
  val_repeats: 4
  keep_best: true
  checkpoint_every_s: 30
  num_threads: 1
  workers: 0
sampler:
  num_threads: 1
  temperature: 0.8
  prior: orthogonal
  repulsion:
    weight: 0.0
    sigma_full: 0.5
    sigma_end: 0.1
  name: heun
  steps: 12
  rho: 7.0
  guidance:
    weight: 1.5
    sigma_start: 2.0
    sigma_full: 0.2
    iterations: 16
    tolerance: 1.0e-05
    clearance: 0.002
    inset: 0.001
    support: true
eval:
  num_samples: 10
  kl:
    grid_size: 128
    bandwidth: scott
    min_std: 0.005
    floor: 1.0e-06
    yaw_bins: 90
    yaw_std_deg: 5.0
  dallebot:
    max_attempts: 10
  workers: 0
  rand_no_coll:
    max_tries: 200
    max_restarts: 100
  gallery_scenes: 4
  benchmark_scenes: null
sim:
  time_step: 0.004166666666666667
  solver_iterations: 50
  table_height: 0.62
  table_margin: 0.05
  success_tolerance: 0.02
  success_yaw_tolerance_deg: 10.0
  knocked_over_tilt_deg: 30.0
  max_speed: 10.0
  num_scenes: 10
  scene_seed: 2029
  max_steps_per_action: 2400
  workers: 0
  repair_goals: true
  arm:
    scale: 1.2
    base_offset: 0.3
    base_height: 0.6
    joint_speed: 2.5
    joint_force: 3000.0
    position_gain: 0.3
    settle_tolerance: 0.003
    cartesian_step: 0.05
    turn_step: 0.1
  ik:
    refinements: 8
    tolerance: 0.001
  suction:
    tip_length: 0.3
    tip_radius: 0.012
    approach_clearance: 0.03
    lowering_speed: 0.15
    lowering_depth: 0.03
    lift_clearance: 0.04
  planner:
    goal_clearance: 0.002
    free_place_step: 0.02
    free_place_margin: 0.01
  arrangement:
    region: 0.6
    gap: 0.005
    attempts: 400
    random_yaw: true
  render:
    width: 320
    gif_width: 240
    gif_frame_steps: 48
  categories:
    plate:
      shape: cylinder
      height: 0.02
      mass: 0.45
      friction: 0.6
      rgba:
      - 0.95
      - 0.95
      - 0.92
      - 1
    bowl:
      shape: cylinder
      height: 0.06
      mass: 0.35
      friction: 0.6
      rgba:
      - 0.85
      - 0.9
      - 1.0
      - 1
    fork:
      shape: box
      height: 0.012
      mass: 0.05
      friction: 0.5
      rgba:
      - 0.6
      - 0.6
      - 0.65
      - 1
    knife:
      shape: box
      height: 0.012
      mass: 0.06
      friction: 0.5
      rgba:
      - 0.45
      - 0.45
      - 0.5
      - 1
    spoon:
      shape: box
      height: 0.012
      mass: 0.04
      friction: 0.5
      rgba:
      - 0.75
      - 0.75
      - 0.8
      - 1
    cup:
      shape: cylinder
      height: 0.08
      mass: 0.25
      friction: 0.6
      rgba:
      - 0.9
      - 0.5
      - 0.3
      - 1
    glass:
      shape: cylinder
      height: 0.11
      mass: 0.2
      friction: 0.6
      rgba:
      - 0.5
      - 0.85
      - 0.95
      - 1
    napkin:
      shape: box
      height: 0.008
      mass: 0.02
      friction: 0.8
      rgba:
      - 0.9
      - 0.3
      - 0.35
      - 1
    saucer:
      shape: cylinder
      height: 0.015
      mass: 0.2
      friction: 0.6
      rgba:
      - 0.95
      - 0.85
      - 0.6
      - 1
    monitor:
      shape: box
      height: 0.25
      mass: 3.0
      friction: 0.6
      rgba:
      - 0.15
      - 0.15
      - 0.18
      - 1
    keyboard:
      shape: box
      height: 0.03
      mass: 0.7
      friction: 0.6
      rgba:
      - 0.3
      - 0.3
      - 0.35
      - 1
    mouse:
      shape: box
      height: 0.035
      mass: 0.1
      friction: 0.6
      rgba:
      - 0.55
      - 0.55
      - 0.6
      - 1
    laptop:
      shape: box
      height: 0.02
      mass: 1.5
      friction: 0.6
      rgba:
      - 0.7
      - 0.72
      - 0.75
      - 1
    mug:
      shape: cylinder
      height: 0.095
      mass: 0.3
      friction: 0.6
      rgba:
      - 0.85
      - 0.25
      - 0.2
      - 1
    notebook:
      shape: box
      height: 0.015
      mass: 0.3
      friction: 0.7
      rgba:
      - 0.2
      - 0.45
      - 0.8
      - 1
    pen:
      shape: box
      height: 0.012
      mass: 0.015
      friction: 0.6
      rgba:
      - 0.1
      - 0.2
      - 0.7
      - 1
    phone:
      shape: box
      height: 0.009
      mass: 0.18
      friction: 0.6
      rgba:
      - 0.1
      - 0.1
      - 0.1
      - 1
    lamp:
      shape: cylinder
      height: 0.25
      mass: 1.2
      friction: 0.7
      rgba:
      - 0.95
      - 0.8
      - 0.3
      - 1
    book:
      shape: box
      height: 0.03
      mass: 0.6
      friction: 0.7
      rgba:
      - 0.45
      - 0.3
      - 0.6
      - 1
joint:
  conditioning: film
  function_dim: 64
  hand: reflection
  steps: 2000
  held_out:
  - office_lefthanded
  held_out_seeds: 1
  mirror:
    office_lefthanded: office_vanilla
domain_names:
- dinner_vanilla
- dinner_lefthanded
- office_vanilla
- office_lefthanded
variants:
- full
- no_llm
- no_vlm
seed: 0
seeds:
- 0
- 1
- 2
ablation_seed_count: null
shard: null
tracking:
  uri: mlflow.db
  artifacts: mlartifacts
profile: {}
