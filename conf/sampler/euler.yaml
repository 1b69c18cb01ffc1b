# Euler's method on the probability-flow ODE, uniform in t from 1 to eps; NFE = steps.
defaults:
  - _common
  - _self_

name: euler
steps: 200
denoise: true     # one last denoising step to sigma = 0 (Tweedie; Song et al. 2021), 1 more NFE
