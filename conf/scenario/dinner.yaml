# The dinner-table scenario: one place setting. Shared by dinner_vanilla and dinner_lefthanded.
scenario: dinner
workspace: {width: 0.9, height: 0.6}
# Size ranges are (min, max) in metres of the axis-aligned top-down footprint.
# `container`: something else may be set on it, so it is placed first (paper, Algorithm 1).
# symmetry: the turns that leave an object the same (DESIGN.md section 5): full for a round
# one, pi for a box-like one (a half turn), none where a handle or a front tells (a cup).
vocabulary:
  plate:  {width: [0.24, 0.28], height: [0.24, 0.28], container: true, symmetry: full}
  bowl:   {width: [0.14, 0.18], height: [0.14, 0.18], container: true, symmetry: full}
  fork:   {width: [0.025, 0.032], height: [0.17, 0.20], symmetry: pi}
  knife:  {width: [0.018, 0.024], height: [0.20, 0.23], symmetry: pi}
  spoon:  {width: [0.035, 0.042], height: [0.15, 0.18], symmetry: pi}
  cup:    {width: [0.10, 0.12], height: [0.075, 0.09], symmetry: none}
  glass:  {width: [0.07, 0.085], height: [0.07, 0.085], symmetry: full}
  napkin: {width: [0.12, 0.16], height: [0.15, 0.19], symmetry: pi}
  saucer: {width: [0.13, 0.15], height: [0.13, 0.15], container: true, symmetry: full}
# What every scene asks for, and what it may add (probability, most copies).
required: {plate: 1, fork: 1, knife: 1}
optional:
  spoon:  {p: 0.7, max_count: 1}
  glass:  {p: 0.6, max_count: 1}
  napkin: {p: 0.35, max_count: 1}
  bowl:   {p: 0.2, max_count: 1}
  cup:    {p: 0.3, max_count: 1}
# An optional object that brings another with it (a cup stands on its saucer).
companions: {cup: saucer}
# Pairs that may overlap on purpose: the first stands on the second.
stacking: {cup: saucer}
max_objects: 8
prompt:
  adjectives: [a neatly set, an elegant, a tidy, a well-arranged, a cosy]
  setting: dinner table place setting
  view: top-down
# Functional rules. `dominant` is the user's writing hand: right for vanilla, left for left-handed.
# kinds: side (left/right of the anchor), behind (+y, far side), in_front (-y), stacked (centre inside).
rules:
  - {kind: side, object: fork, anchor: plate, side: non_dominant}
  - {kind: side, object: knife, anchor: plate, side: dominant}
  - {kind: side, object: spoon, anchor: plate, side: dominant}
  - {kind: side, object: spoon, anchor: knife, side: dominant}
  - {kind: behind, object: glass, anchor: knife}
  - {kind: side, object: glass, anchor: plate, side: dominant}
  - {kind: side, object: napkin, anchor: plate, side: non_dominant}
  - {kind: side, object: napkin, anchor: fork, side: non_dominant}
  - {kind: behind, object: bowl, anchor: plate}
  - {kind: side, object: saucer, anchor: plate, side: dominant}
  - {kind: side, object: cup, anchor: plate, side: dominant}      # with or without its saucer: the drinking side
  - {kind: stacked, object: cup, anchor: saucer}
# Orientation rules (kinds: aligned: square to the user, yaw 0; parallel_to: the anchor's yaw;
# faces: the heading, a cup's handle, to the `side` hand), each within tolerance_deg, modulo the
# object's symmetry. Not part of the functional accuracy (the paper's score is positions).
orientation_rules:
  - {kind: aligned, object: fork, tolerance_deg: 10}
  - {kind: parallel_to, object: knife, anchor: fork, tolerance_deg: 10}
  - {kind: parallel_to, object: spoon, anchor: knife, tolerance_deg: 10}
  - {kind: aligned, object: napkin, tolerance_deg: 10}
  - {kind: faces, object: cup, side: dominant, tolerance_deg: 10}
# Pairs whose relative positions the marginal KL compares (paper, Table I).
kl_pairs: [[plate, fork], [plate, knife], [plate, spoon]]
