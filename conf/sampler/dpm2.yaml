# DPM-Solver-2 (Lu et al. 2022): a midpoint in log sigma on a Karras schedule; NFE = 2 steps - 1.
defaults:
  - _common
  - _self_

name: dpm2
steps: 10
rho: 7.0
