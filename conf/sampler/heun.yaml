# Heun's 2nd-order method on a Karras schedule of the probability-flow ODE (Karras et al. 2022,
# Algorithm 1); NFE = 2 steps - 1. The default: RK45's quality at a tenth of its NFE.
name: heun
steps: 18
rho: 7.0
