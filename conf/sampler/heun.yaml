# Heun's 2nd-order method on a Karras schedule of the probability-flow ODE.
name: heun
steps: 18
rho: 7.0
