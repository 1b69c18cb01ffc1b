# Shared by every solver (each file's defaults list).
# Torch threads while sampling. One: on a shared machine a second OpenMP thread that waits for a
# busy core makes each network call 10-100x slower (docs/diffusion.md), and sampling calls the
# network hundreds of times.
num_threads: 1
# The prior's noise is scaled by it: 1 samples the model's own distribution, below 1 a sharper one
# (fewer rare layouts, each goal nearer the common ones). 0.8, chosen on the four val splits:
# coverage at most 0.2% worse than at 1 in each, single-goal distance 17-24% lower, the rules kept
# more often (docs/diffusion.md, "Temperature"); the evaluation reports temperature 1 as a row too.
temperature: 0.8
# The K prior draws of one scene: iid (independent), or orthogonal (directions orthogonal in blocks
# of the layout's dimension, lengths chi-distributed: each draw alone is still N(0, sigma_max^2 I),
# so each goal comes from the same distribution, but the K goals of a scene start further apart).
# orthogonal, chosen on the four val splits: coverage 3-13% better than iid in each at temperature
# 0.8, the rest level (docs/diffusion.md, "Orthogonal prior draws"); Ours (temperature 1, iid) is a row.
prior: orthogonal
# Particle guidance between the K goals of a scene (lvdiffusor.diffusion.repulsion): each denoised
# estimate moves `weight` times its kernel-weighted displacement from the others of its scene (median
# bandwidth, metres), at full weight at and above sigma_full, ramping to 0 at sigma_end (log-linear).
# 0: none, and so the K goals stay K draws of the model.
repulsion:
  weight: 0.0
  sigma_full: 0.5
  sigma_end: 0.1
