# pybullet execution of the rearrangement (paper, Algorithm 1). Every timeout is in simulation
# steps, never wall-clock, so runs are reproducible.
time_step: 0.004166666666666667   # 1/240 s
solver_iterations: 50               # enough for the weld and the stacks; 150 costs 2-3x the time
table_height: 0.62                # table top above the floor (m)
table_margin: 0.05                # the table top is the workspace plus this rim on every side (m)
success_tolerance: 0.02           # an object succeeds within 2 cm of its goal, upright, on the table,
success_yaw_tolerance_deg: 10.0   # and turned within 10 degrees of its goal yaw, modulo its symmetry (issue 31)
knocked_over_tilt_deg: 30.0
max_speed: 10.0                   # m/s; an object faster than this (or NaN) is a physics explosion
num_scenes: 10                    # test scenes the `execute` stage runs per domain
# The execution split: num_scenes test scenes of `full` drawn at random with this seed, fresh
# since issue 29 (the first scenes were the ones the planner was debugged on). A planner change is
# justified by a unit test on a constructed scene (tests/test_sim.py), never by this split's score.
scene_seed: 2029
max_steps_per_action: 2400        # step bound of every wait loop (10 s of simulated time)
workers: 0                        # processes for the episodes (0: one per core); every episode is its own world, the same results with any number
repair_goals: true                # move a sampled goal's overlapping boxes apart before executing (sim/goal_repair.py)
arm:
  # UR10 kinematics (the paper's arm), lengths scaled so that one fixed mount reaches the
  # whole office desk; the base stands on a pedestal behind the near (-y) edge.
  scale: 1.2
  base_offset: 0.3                # behind the near edge (m)
  base_height: 0.6                # above the table top (m)
  joint_speed: 2.5                # rad/s, the fastest joint of every move
  joint_force: 3000.0             # N m
  position_gain: 0.3
  settle_tolerance: 0.003         # rad: a move ends when every joint is this close
  cartesian_step: 0.05            # m between IK waypoints of a straight tip move
  turn_step: 0.1                  # rad the tool turns about z between IK waypoints (the held object turns to its goal yaw in transit)
ik:
  refinements: 8
  tolerance: 0.001                # m, tip position
suction:
  tip_length: 0.3
  tip_radius: 0.012
  approach_clearance: 0.03        # the tip stops this far above a top before lowering (m)
  lowering_speed: 0.15            # m/s while lowering until contact
  lowering_depth: 0.03            # how far past the expected contact it may lower (m)
  lift_clearance: 0.04            # a held object passes this high over the tallest other (m)
planner:
  goal_clearance: 0.002           # getClosestPoints distance: closer than this is a collision (m)
  free_place_step: 0.02           # grid of candidate places for moving a blocker away (m)
  free_place_margin: 0.01         # a moved-away object keeps this gap to everything (m)
arrangement:
  # The initial, cluttered arrangement: objects packed into the central part of the workspace
  # (growing it when they do not fit), with a small gap, each turned to a uniform random yaw
  # (folded by its symmetry) when random_yaw is on, as objects lie on a cluttered table.
  region: 0.6
  gap: 0.005
  attempts: 400
  random_yaw: true
render:
  width: 320                      # before/after images (px)
  gif_width: 240
  gif_frame_steps: 48             # one GIF frame every this many steps (0.2 s)
# The primitive of each category: shape (box or cylinder of diameter min(width, height)),
# height (m), mass (kg), friction and colour (RGBA).
categories:
  plate:    {shape: cylinder, height: 0.02,  mass: 0.45, friction: 0.6, rgba: [0.95, 0.95, 0.92, 1]}
  bowl:     {shape: cylinder, height: 0.06,  mass: 0.35, friction: 0.6, rgba: [0.85, 0.9, 1.0, 1]}
  fork:     {shape: box,      height: 0.012, mass: 0.05, friction: 0.5, rgba: [0.6, 0.6, 0.65, 1]}
  knife:    {shape: box,      height: 0.012, mass: 0.06, friction: 0.5, rgba: [0.45, 0.45, 0.5, 1]}
  spoon:    {shape: box,      height: 0.012, mass: 0.04, friction: 0.5, rgba: [0.75, 0.75, 0.8, 1]}
  cup:      {shape: cylinder, height: 0.08,  mass: 0.25, friction: 0.6, rgba: [0.9, 0.5, 0.3, 1]}
  glass:    {shape: cylinder, height: 0.11,  mass: 0.2,  friction: 0.6, rgba: [0.5, 0.85, 0.95, 1]}
  napkin:   {shape: box,      height: 0.008, mass: 0.02, friction: 0.8, rgba: [0.9, 0.3, 0.35, 1]}
  saucer:   {shape: cylinder, height: 0.015, mass: 0.2,  friction: 0.6, rgba: [0.95, 0.85, 0.6, 1]}
  monitor:  {shape: box,      height: 0.25,  mass: 3.0,  friction: 0.6, rgba: [0.15, 0.15, 0.18, 1]}
  keyboard: {shape: box,      height: 0.03,  mass: 0.7,  friction: 0.6, rgba: [0.3, 0.3, 0.35, 1]}
  mouse:    {shape: box,      height: 0.035, mass: 0.1,  friction: 0.6, rgba: [0.55, 0.55, 0.6, 1]}
  laptop:   {shape: box,      height: 0.02,  mass: 1.5,  friction: 0.6, rgba: [0.7, 0.72, 0.75, 1]}
  mug:      {shape: cylinder, height: 0.095, mass: 0.3,  friction: 0.6, rgba: [0.85, 0.25, 0.2, 1]}
  notebook: {shape: box,      height: 0.015, mass: 0.3,  friction: 0.7, rgba: [0.2, 0.45, 0.8, 1]}
  pen:      {shape: box,      height: 0.012, mass: 0.015, friction: 0.6, rgba: [0.1, 0.2, 0.7, 1]}
  phone:    {shape: box,      height: 0.009, mass: 0.18, friction: 0.6, rgba: [0.1, 0.1, 0.1, 1]}
  lamp:     {shape: cylinder, height: 0.25,  mass: 1.2,  friction: 0.7, rgba: [0.95, 0.8, 0.3, 1]}
  book:     {shape: box,      height: 0.03,  mass: 0.6,  friction: 0.7, rgba: [0.45, 0.3, 0.6, 1]}
