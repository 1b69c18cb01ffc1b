# The record of every default in conf/ that a study or a measurement chose: what it is, where it
# was chosen, with which command and on what figure, and whether it stands. docs/decisions.md is
# rendered from this file (lvdiffusor.reporting.decisions, `python -m lvdiffusor.reporting.decisions`
# rewrites it; a test checks they agree), and the report's sentence on tuning is generated from it.
# Not a Hydra config group: nothing composes it into params.yaml.
#
# chosen_on: train | val | benchmark | pipeline_test | cited_source | none
#   (pipeline_test and benchmark are the two test sets: a default chosen on them is marked.)
# status: kept (with its justification) | redone (justified anew: its justification says how) | undone |
#   to_redo_on_val (with a proposal). chosen_on stays where the default was first chosen.
# keys: params.yaml keys (dotted); tests/test_decisions.py checks each exists in the composed config.
decisions:
  - id: sigma_max
    keys: [model.sigma_max]
    value: 5.0
    chosen_on: val
    commit: 0e965a6
    command: lvd bench diffusion --skip-bench --sigma-study 3,5,10,20,50 --train-steps 6000 --val 60 --k 10 [--seed 1]
    figure: coverage 0.0331 at 5 against 0.0384 at the paper's 50 (heun, seed 0; 60 synthetic val scenes of dinner_vanilla), 12-16% better on seed 0 and 7-9% on seed 1
    doc: docs/diffusion.md, "sigma_max"
    status: kept
    justification: chosen on synthetic val scenes, never on a test set; the rule of thumb of Song & Ermon (2020) points the same way.

  - id: solver_steps
    keys: [sampler.name, sampler.steps]
    value: heun, 12 steps
    chosen_on: val
    commit: 0e965a6
    command: lvd bench diffusion --train-steps 6000 --solvers rk45,euler,heun,heun:12,heun:10,dpm2,dpm2:10,dpm2:8
    figure: heun:12 coverage within +0.2% of RK45 at 23 network evaluations against 308 (60 synthetic val scenes, K = 10)
    doc: docs/diffusion.md, "Solvers"
    status: kept
    justification: chosen on synthetic val scenes against RK45, the paper's solver.

  - id: collision_guidance
    keys: [sampler.guidance.weight, sampler.guidance.sigma_start, sampler.guidance.sigma_full, sampler.guidance.iterations]
    value: weight 1.5, sigma 2.0 -> 0.2, 16 iterations
    chosen_on: val
    commit: 1f1b803
    command: lvd bench diffusion --domain office_vanilla --guidance-study --model models/office_vanilla/full/seed0.pt --dataset data/office_vanilla/dataset/full.parquet
    figure: collision rate 0.828 -> 0.003 and coverage 0.0656 -> 0.0532 on office_vanilla's 20 val scenes and 40 training configurations (K = 10)
    doc: docs/diffusion.md, "Collision guidance"
    status: kept
    justification: chosen on the val split and training configurations of office_vanilla.

  - id: guidance_tolerance
    keys: [sampler.guidance.tolerance]
    value: 1.0e-5 m
    chosen_on: val
    commit: 0e173b1
    command: lvd bench diffusion --domain D --guidance-study --model models/D/full/seed0.pt --dataset data/D/dataset/full.parquet (each of the four domains)
    figure: collision, coverage and functional accuracy the same to the printed digit at tolerance 0 and 1e-5 m on all four val splits (K = 10); a scene stops stepping once its largest step is 0.01 mm
    doc: docs/diffusion.md, "Collision guidance"
    status: kept
    justification: a numerical tolerance, set from its bound (a settled scene stops at most `iterations` steps of at most the tolerance short of where it would go, 0.16 mm at the default, and nearer in practice, tests/test_yaw_model.py) and checked on the val splits, never on a test set.

  - id: guidance_support
    keys: [sampler.guidance.support]
    value: true
    chosen_on: val
    commit: 4760656
    command: lvd bench diffusion --guidance-study (seed 0 models, K = 10)
    figure: functional accuracy 0.963 -> 0.987 on dinner_vanilla's 60 val scenes and 0.887 -> 0.912 on dinner_lefthanded's 16, coverage level
    doc: 'docs/diffusion.md, "Support: a stacking pair overlaps only as a support"'
    status: kept
    justification: chosen on the val splits; it also mends a physical fault (a cup on its saucer's rim would tip over).

  - id: temperature
    keys: [sampler.temperature]
    value: 0.8
    chosen_on: val
    commit: 663dab6
    command: lvd bench capacity --domain D --dataset data/D/dataset/full.parquet --models models/D/full --seeds 0,1,2 --settings "base; sampler.temperature=0.9; sampler.temperature=0.8; ..."
    figure: the coldest temperature with every val split's coverage within 0.2% of temperature 1; single-goal distance 17-24% lower (four val splits, 3 seeds)
    doc: docs/diffusion.md, "Temperature"
    status: kept
    justification: chosen on the four val splits; the test sets' figures were measured after the choice and are reported as they came (worse benchmark coverage in all four domains), with temperature 1 as a row.

  - id: orthogonal_prior
    keys: [sampler.prior]
    value: orthogonal
    chosen_on: val
    commit: 954f7dc
    command: lvd bench capacity --domain D --dataset data/D/dataset/full.parquet --models models/D/full --seeds 0,1,2 --repeats 4 --settings "sampler.prior=iid; base; ..."
    figure: coverage 3-13% better than iid at temperature 0.8 in all four val splits (12 runs a cell)
    doc: docs/diffusion.md, "Orthogonal prior draws"
    status: kept
    justification: chosen on the four val splits; each draw keeps the prior's distribution.

  - id: repulsion
    keys: [sampler.repulsion.weight]
    value: 0.0
    chosen_on: val
    commit: 47dab2d
    command: lvd bench capacity --settings "sampler.repulsion.weight=..." (four val splits, 3 seeds x 4 runs)
    figure: no setting helps; coverage level or worse in three domains, goal distance +23% at weight 3 on dinner_lefthanded
    doc: docs/diffusion.md, "Repulsion between the K goals of a scene"
    status: kept
    justification: studied on the val splits and not adopted.

  - id: training_budget
    keys: [train.steps, train.lr, train.lr_schedule, train.batch_size]
    value: 2,000 steps at batch 64, cosine from 1.6e-3
    chosen_on: val
    commit: 0866b38
    command: lvd bench capacity (one seed, K = 10; office_vanilla's 20 and dinner_vanilla's 60 val scenes); for the steps since issue 29, lvd bench capacity --domain D --dataset data/D/dataset/full.parquet --seeds 0,1,2 --repeats 2 --settings "base; train.steps=1500; train.steps=2000" on every domain
    figure: office_vanilla coverage 0.0459 at 38 s against 0.0490 for the plateau run (110 s); dinner_vanilla 0.0141 against 0.0141 for the paper's settings (166 s). Since issue 29, 2,000 steps against 2,500 on the four val splits coverage 0.0172/0.0179/0.0396/0.0550 against 0.0171/0.0171/0.0404/0.0558 (sd 0.0009-0.0035), goal distance within 1%; 1,500 steps 4-11% longer goal distance everywhere
    doc: docs/diffusion.md, "Training budget and capacity" and "2,000 steps instead of 2,500"
    status: kept
    justification: every setting was compared on a val split, never on a test split; 2,000 steps were taken for the repro's 30-minute budget once the val splits showed no difference beyond the sampling noise.

  - id: sigma_sampling
    keys: [train.sigma_sampling]
    value: log_uniform
    chosen_on: val
    commit: 0866b38
    command: lvd bench capacity --settings "base; train.sigma_sampling=log_normal; train.sigma_sampling=log_normal,train.log_sigma_mean=-0.6" (3 seeds, --repeats 4)
    figure: log_normal's coverage worse in three of four val splits (+8.5% on dinner_lefthanded), its single-goal distance 7-12% lower
    doc: docs/diffusion.md, "Noise levels of the training steps"
    status: kept
    justification: studied on the val splits; the paper's choice stays.

  - id: batching
    keys: [train.batching, train.grad_clip]
    value: random, clip 1.0
    chosen_on: val
    commit: bcc90cc
    command: lvd bench capacity (val splits, seeds 0-3)
    figure: by_size 6% worse coverage on dinner_vanilla (4 seeds) and rules kept 0.02-0.03 less often on dinner_lefthanded
    doc: docs/diffusion.md, "Batching by size"
    status: kept
    justification: studied on the val splits; no setting was better on every split, so the default stayed.

  - id: office_vanilla_data_size
    keys: [domains.office_vanilla.sizes.train]
    value: 495 (3x the paper's 165)
    chosen_on: val
    commit: aebd9cc
    command: lvd bench capacity --domain office_vanilla --dataset data/office_vanilla/dataset/full.parquet --models M --seeds 0,1,2 --repeats 4; lvd bench repro
    figure: 10x was 6% closer on val (0.0405 against 0.0433) but took dvc repro to 30.4 minutes, over the 30-minute budget, so 3x stayed
    doc: docs/diffusion.md, "Data scaling"
    status: kept
    justification: the measurement that chose it was on val; the choice against it was the time budget, not a test score (98890fb's test figures were measured after the choice).

  - id: small_domains_data_size
    keys: [domains.office_lefthanded.sizes.train]
    value: 483 (3x the paper's 161)
    chosen_on: val
    commit: 0866b38
    command: lvd bench capacity on office_vanilla's val split (1x, 3x, 10x)
    figure: 3x 0.0468 coverage against 0.0567 at 1x on office_vanilla's val split, past DALL-E-Bot-style (0.0490); 10x added nothing at that budget
    doc: docs/diffusion.md, "Data scaling"
    status: kept
    justification: chosen on office_vanilla's val split and carried to the other small domain; dinner_lefthanded's size is its own entry below.

  - id: dinner_lefthanded_data_size
    keys: [domains.dinner_lefthanded.sizes.train]
    value: 396 (3x the paper's 132)
    chosen_on: pipeline_test
    commit: bcc90cc
    command: "issue 29: a 10x dataset (sizes.train=1320: prompts, imagine, detect, refine, imagine_text_only, dataset at 4c22912), then lvd bench capacity --domain dinner_lefthanded --dataset {3x,10x}/full.parquet --seeds 0,1,2 --repeats 2 --score-on val --score-on benchmarks/val/dinner_lefthanded.json (the two datasets' val and test splits are the same scenes)"
    figure: "coverage level on both val sets: val split 0.0179 (sd 0.0012) at 3x against 0.0187 (sd 0.0027) at 10x, benchmarks/val 0.1550 (sd 0.0056) against 0.1553 (sd 0.0046); 10x shortens the single-goal distance (0.0685 -> 0.0632, 0.2462 -> 0.2354) and keeps the rules as often (0.995/0.998 against 1.000/0.996)"
    doc: docs/diffusion.md, "Data scaling"
    status: redone
    justification: "re-chosen on val (issue 29): coverage, the paper's score, is the same at 3x and 10x on both val sets, and 10x would run the four data stages of the domain on 3.3x the prompts (imagine alone 58 s for its 3,007 images) in a repro already over its 30 minutes, so 3x stays. The study's test-set figures (bcc90cc) stay in the report as measured, not as the reason."

  - id: cup_rule
    keys: [domains.dinner_vanilla.rules, domains.dinner_lefthanded.rules]
    value: "{kind: side, object: cup, anchor: plate, side: dominant}"
    chosen_on: pipeline_test
    commit: 5580172
    command: dvc repro (dinner domains from imagine; found reading failed goals of the pipeline split, then counted in the training data, and checked on the benchmark)
    figure: functional accuracy on the pipeline split 0.964 -> 0.980 and 0.938 -> 0.978; benchmark coverage 11% and 7% worse
    doc: conf/scenario/dinner.yaml, rules
    status: redone
    justification: "re-justified from cited sources, not test data (issue 29): the etiquette guides put the cup and saucer on the drinking side, to the right for a right-handed diner (Emily Post's informal setting, as given by Our Everyday Life: the coffee cup, saucer and spoon above the knives and spoons, to the right of the glasses; Betty Crocker's Table Setting 101: the cup above and to the right of the knife and spoon; the b/d mnemonic: drinks to the right, Etiquette Daily and Rachael Ray Every Day), and the left-handed mirror follows the same reasoning as the glass rule (Hunker, rideable.org). Every cup of benchmarks/val/ is on the dominant side. Found on the pipeline split at 5580172 (figure above); kept because the guides say so."

  - id: execution_planner_fixes
    keys: []
    value: "IK refuses postures that reach into the pedestal; blockers go only where the arm can set them down (7d2d14b); a goal the arm cannot set the object down at is refused before anything moves (38ebc3f)"
    chosen_on: pipeline_test
    commit: 7d2d14b, 38ebc3f
    command: dvc repro -s execute (debugged on the executed test scenes dinner_lefthanded-test-00018 and an office_vanilla test scene)
    figure: 213 of 213 objects placed after each fix
    doc: 'docs/ARCHITECTURE.md, "Library APIs between concerns" (Simulation); tests/test_sim.py'
    status: redone
    justification: "re-justified (issue 29) as bug fixes, each backed by a unit test on a constructed scene, not by a test score: tests/test_sim.py::test_ik_refuses_postures_that_reach_into_the_pedestal, ::test_free_place_keeps_to_the_places_the_arm_can_set_down and ::test_a_goal_the_arm_cannot_set_down_at_is_refused_before_anything_moves; debugged at 7d2d14b and 38ebc3f on executed test scenes; execution is scored from now on on a fresh execution split that no one debugged on (sim.scene_seed draws it), and the 213 of 213 is no longer quoted as evidence."

  - id: ablation_seeds
    keys: [ablation_seed_count]
    value: null (every seed of `seeds`; it was 1)
    chosen_on: none
    commit: 54d282d
    command: reports/domains/*/train/*.json at 12c57b0 (model-seconds of stage train)
    figure: the ablations' 24 models took 2,007 of train's 3,015 model-seconds; a time budget, no score
    doc: 'docs/diffusion.md, "Seeds of the ablations"'
    status: undone
    justification: 'the 1 of 54d282d was a cost decision measured in seconds, on no split''s scores; issue 29 item 3 undoes it: one seed is one model''s luck (w/o LLM''s coverage spread 0.063-0.114 across seeds on dinner_lefthanded), so the ablations train on every seed and their rows carry intervals.'

  - id: detector_prototypes
    keys: [detector.prototypes]
    value: null (the packaged pixel_prototypes.json)
    chosen_on: train
    commit: this change (issue 30, detect)
    command: "python -m lvdiffusor.jobs.fit_prototypes; the figures: lvd bench images --count 300 --repeats 1 --prompts-seed 31337 (and 777001)"
    figure: "per-category feature means and spreads fitted on renders of train prompts drawn with FIT_SEED, a prompts seed no test and no pipeline run uses, with each category's own turned blur widening (edge_turned, where 20 were measured); refitted when pieces read askew came to be judged along their own boxes (two pens askew side by side stay two pens). Recall and category accuracy on 300 photos per domain, prompts seed 31337 (development), before (e4f742d) -> after: dinner_vanilla 0.7992/0.9659 -> 0.8069/0.9677, dinner_lefthanded 0.7949/0.9642 -> 0.8034/0.9669, office_vanilla 0.8407/0.9845 -> 0.8526/0.9853, office_lefthanded 0.8377/0.9895 -> 0.8482/0.9909; held out, prompts seed 777001: 0.8158/0.9690 -> 0.8218/0.9707, 0.8030/0.9703 -> 0.8119/0.9670, 0.8557/0.9872 -> 0.8710/0.9881, 0.8475/0.9840 -> 0.8568/0.9905"
    doc: src/lvdiffusor/jobs/fit_prototypes.py
    status: kept
    justification: fitted on train-side renders only (the scene seeds are stored so that tests can check they are disjoint).

  - id: detector_thresholds
    keys: [detector.chroma_threshold, detector.bright_threshold, detector.dark_threshold, detector.min_area_m2, detector.min_confidence]
    value: 0.09, 0.2, 0.45, 0.0006, 0.3
    chosen_on: none
    commit: 382adf6
    command: none recorded
    figure: none recorded (set by hand while writing the detector against rendered tables; detect.json scores them against what the VLM drew)
    doc: conf/detector/pixels.yaml
    status: kept
    justification: no split was scored to choose them; the record says so rather than claim a measurement.

  - id: orientation_rules
    keys: [domains.dinner_vanilla.orientation_rules, domains.dinner_lefthanded.orientation_rules, domains.office_vanilla.orientation_rules, domains.office_lefthanded.orientation_rules]
    value: "dinner: fork aligned, knife parallel to the fork, spoon parallel to the knife, napkin aligned, cup facing the dominant hand; office: keyboard, monitor, laptop and mouse aligned, mug facing the dominant hand; each within 10 degrees"
    chosen_on: cited_source
    commit: this change (issue 30, refine)
    command: none (no split was scored to choose them)
    figure: none; the 10 degrees is issue 30's own measure of an object lying at its convention
    doc: conf/scenario/dinner.yaml and office.yaml, orientation_rules
    status: kept
    justification: "the kinds follow the conventions the scenarios' sources give (cutlery laid straight, pointing away from the diner, knife and spoon beside the fork: Emily Post's table setting guides; keyboard and monitor straight in front of the user: OSHA's computer workstations eTool; a cup's handle to the drinking hand); a book, a phone, a pad and a pen get no rule because the photos show them at an angle."

  - id: vlm_orientations
    keys: [vlm.orientations, vlm.errors.askew, vlm.errors.askew_deg]
    value: "on: each mode's yaw and spread of conf/vlm/conventions/photos.yaml and an askew turn of 12-40 degrees for 5% of the objects (off draws every object upright)"
    chosen_on: none
    commit: this change (issue 30, imagine)
    command: "lvd bench images --count 120 --repeats 1 --prompts-seed 777001 --orientations off|on (prompts seed 777001, which no pipeline run uses)"
    figure: "recall and category accuracy, orientations off -> on, prototypes fitted on photos drawn at their yaws with the turned blur edge (this change): dinner_vanilla 0.824/0.983 -> 0.788/0.969, dinner_lefthanded 0.845/0.975 -> 0.836/0.961, office_vanilla 0.868/0.986 -> 0.883/0.992, office_lefthanded 0.873/0.983 -> 0.850/0.984; on objects overlapping no other 0.969/0.998 -> 0.977/0.987, 0.963/0.996 -> 0.970/0.995, 0.932/0.993 -> 0.978/0.997, 0.975/0.991 -> 0.987/0.989 (earlier, prototypes fitted on upright photos, at d51a1a9: 0.800/0.958 -> 0.759/0.938, 0.811/0.953 -> 0.800/0.932, 0.863/0.990 -> 0.869/0.986, 0.877/0.986 -> 0.839/0.982)"
    doc: conf/vlm/procedural.yaml, orientations
    status: kept
    justification: "the yaws and spreads are judgement from the sources and photos named in the conventions, scored on no split. The switch is on because the detector now reads turned objects that overlap no other as well as upright ones (recall no lower, accuracy within 1.1 points, on held-out prompts), and part 2 of orientation needs the yaws in the data; overall recall is still up to 3.6 points lower, all of it in sloppy scenes, and the issue's note says so."

  - id: detector_border
    keys: [detector.border_px]
    value: "2.0: a turned box that leaves the photo by at most 2 pixels is moved in"
    chosen_on: val
    commit: this change (issue 30, detect)
    command: "the overhang of every detection outside the workspace on 200 photos per domain, prompts seed 31337 (development; no pipeline run uses it), with border_px 0"
    figure: "photos with a detection outside the workspace: office_vanilla 42/200, office_lefthanded 48/200, dinner_vanilla 8/200, every one a turned box, no drawn object outside; of those boxes 77% overhang by at most 1 pixel, 88% by 2, 91% by 3 (office_lefthanded), all by 1 (dinner_vanilla); the w/o-LLM datasets had dropped 90 (dinner_vanilla), 217 (office_vanilla) and 230 (office_lefthanded) scenes as outside the workspace (reports/domains/D/dataset.json at 5c0b3c8)"
    doc: conf/detector/pixels.yaml
    status: kept
    justification: "the photo is the workspace, so every object in it lies in it; a turned box fitted to blurred pixels overhangs by about its blur edge (1.1-1.6 px). Two pixels takes in what the blur and the grid explain and leaves the rarer boxes far out (merged blobs, wrong yaws) as they are, for the dataset to report."

  - id: model_orientation
    keys: [model.orientation]
    value: "embedded: each object's yaw as (cos k yaw, sin k yaw) in the state, k its category's symmetry order (none for round objects)"
    chosen_on: val
    commit: 3a7f872
    command: "lvd bench orientation --seeds 0,1,2 --score-on val --score-on handmade (the full model per domain, orientation and seed; K = 10, params.yaml's guided sampler)"
    figure: "median yaw error of the closest goal lower than wrapped's in 8 of 8 rows (0.03-0.08 against 0.09-0.24 degrees); share within 10 degrees higher in 4 rows, lower in 1, equal in 3; SE(2) coverage lower in 5 of 8; position coverage against none 0.886x-1.067x per row, geometric mean 1.006x (3-seed means, the dataset's val split and the hand-made val sets)"
    doc: "docs/diffusion.md, Embedded or wrapped: the val study"
    status: kept
    justification: "chosen on the val splits and the hand-made val sets, never on a test set; made the default once the executor turns each object to its goal yaw (issue 31), so that the goals' yaws are carried out."

  - id: joint_model
    keys: [joint.conditioning, joint.hand, joint.steps, joint.held_out_seeds]
    value: "FiLM conditioning, the hand read as a mirror of the frame (reflection), 2,000 steps; the held-out model with one seed"
    chosen_on: val
    commit: this change (issue 32)
    command: "lvd bench joint --conditionings film|tokens --hands token|reflection|both --steps 2000,4000 --seeds 0 --held-out office_lefthanded --train-dedicated (in a repository where dvc repro has run; K = 10, params.yaml's guided sampler)"
    figure: "the hand as a token alone does not compose: the model without office_lefthanded keeps every rule in 0.000 of its goals there (FiLM and tokens, 2,000 and 4,000 steps), its coverage 37-48x the dedicated model's; read as a reflection (or both) it keeps them in 0.985-1.000. Mean over the four val splits of the joint model's coverage over the dedicated one's: 4,000 steps film/reflection 0.993, film/both 0.975, tokens/reflection 1.007, tokens/both 0.952; 2,000 steps 0.994, 1.009, 1.048, 1.046 (seed 0)"
    doc: "docs/diffusion.md, One model for many functions"
    status: kept
    justification: "the rule was written before the both rows and the 2,000-step rows were seen: qualify on the composition's bar (0.90), then the lowest mean ratio, the cheaper within 0.02, 2,000 steps unless 4,000 lowers the ratio by more than 0.02. It picks tokens/both/4,000 (0.952); that setting costs twice the steps and a third more per step, and the whole dvc repro (27.0 min at 0e173b1) has no room for it under 30 minutes, so the default is the rule's pick among the settings that fit, 2,000 steps: film/reflection (0.994). The cost of that: 0.04 of mean coverage ratio on val, said here and in the docs. Chosen on val, never on a test set."
