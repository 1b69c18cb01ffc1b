# Heun's 2nd-order method on a Karras schedule of the probability-flow ODE (Karras et al. 2022,
# Algorithm 1); NFE = 2 steps - 1 = 23: RK45's coverage within 1% at 1/13 of its NFE (docs/diffusion.md).
defaults:
  - _common
  - _self_

name: heun
steps: 12
rho: 7.0
