# Collision guidance (lvdiffusor.diffusion.guidance): on the low-noise part of the schedule the
# denoised estimate takes `iterations` steps down a penalty on box overlap (plus `clearance`) and
# on leaving the workspace (plus `inset`); weight 1 separates an isolated pair in one step.
# The weight ramps from 0 at sigma_start to `weight` at sigma_full (log-linear; normalised units,
# layouts in [-1, 1]). Chosen on the val split (docs/diffusion.md, "Collision guidance").
weight: 1.5
sigma_start: 2.0
sigma_full: 0.2
iterations: 16
tolerance: 1.0e-5 # metres: a scene whose largest step is no more has settled (it leaves the iterations)
clearance: 0.002   # metres
inset: 0.001       # metres
support: true      # a cup touching its saucer must stand on it (a stacking pair overlaps only as a support)
