# Unguided sampling: the model's goals as they come (`-S sampler/guidance=none`).
weight: 0.0
sigma_start: 2.0
sigma_full: 0.2
iterations: 1
tolerance: 0.0
clearance: 0.0
inset: 0.0
support: false
