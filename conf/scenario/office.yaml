# The office-desk scenario. Shared by office_vanilla and office_lefthanded.
scenario: office
workspace: {width: 1.4, height: 0.8}
# symmetry: the turns that leave an object the same (DESIGN.md section 5): full for a round
# one, pi for a box-like one (a half turn), none where a handle or a front tells (a cup).
vocabulary:
  monitor:  {width: [0.50, 0.60], height: [0.18, 0.24], symmetry: pi}
  keyboard: {width: [0.40, 0.45], height: [0.13, 0.16], symmetry: pi}
  mouse:    {width: [0.06, 0.07], height: [0.10, 0.12], symmetry: pi}
  laptop:   {width: [0.30, 0.35], height: [0.21, 0.24], symmetry: pi}
  mug:      {width: [0.10, 0.12], height: [0.08, 0.095], symmetry: none}
  notebook: {width: [0.15, 0.21], height: [0.21, 0.28], symmetry: pi}
  pen:      {width: [0.012, 0.016], height: [0.13, 0.15], symmetry: pi}
  phone:    {width: [0.07, 0.08], height: [0.14, 0.16], symmetry: pi}
  lamp:     {width: [0.15, 0.19], height: [0.15, 0.19], symmetry: full}  # drawn as its round shade: no heading to see
  book:     {width: [0.15, 0.19], height: [0.22, 0.26], symmetry: pi}
required: {monitor: 1, keyboard: 1, mouse: 1}
optional:
  mug:      {p: 0.6, max_count: 1}
  notebook: {p: 0.45, max_count: 1}
  pen:      {p: 0.4, max_count: 2}
  phone:    {p: 0.4, max_count: 1}
  lamp:     {p: 0.3, max_count: 1}
  book:     {p: 0.3, max_count: 2}
  laptop:   {p: 0.15, max_count: 1}
companions: {}
stacking: {}
max_objects: 9
prompt:
  adjectives: [a tidy, an organised, a minimalist, a well-arranged, a clean]
  setting: office desk
  view: top-down
rules:
  - {kind: behind, object: monitor, anchor: keyboard}
  - {kind: side, object: mouse, anchor: keyboard, side: dominant}
  - {kind: side, object: mug, anchor: keyboard, side: dominant}
  - {kind: side, object: pen, anchor: keyboard, side: dominant}
  - {kind: side, object: notebook, anchor: keyboard, side: non_dominant}
  - {kind: side, object: phone, anchor: keyboard, side: non_dominant}
  - {kind: side, object: lamp, anchor: keyboard, side: non_dominant}
  - {kind: side, object: book, anchor: keyboard, side: non_dominant}
  - {kind: side, object: laptop, anchor: keyboard, side: non_dominant}
# Orientation rules (see conf/scenario/dinner.yaml): keyboard and screens square to the user, the
# mouse pointing away from them, the mug's handle to the mousing hand. A book, a phone, a pad or a
# pen may lie turned.
orientation_rules:
  - {kind: aligned, object: keyboard, tolerance_deg: 10}
  - {kind: aligned, object: monitor, tolerance_deg: 10}
  - {kind: aligned, object: laptop, tolerance_deg: 10}
  - {kind: aligned, object: mouse, tolerance_deg: 10}
  - {kind: faces, object: mug, side: dominant, tolerance_deg: 10}
kl_pairs: [[keyboard, mouse], [keyboard, mug], [monitor, keyboard]]
