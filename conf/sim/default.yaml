time_step: 0.004166666666666667   # 1/240 s
solver_iterations: 150
table_height: 0.62
success_tolerance: 0.02
num_scenes: 10
max_steps_per_action: 2400
