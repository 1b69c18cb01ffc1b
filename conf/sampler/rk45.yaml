# The paper's solver: scipy RK45 on the probability-flow ODE from t = 1 to eps.
defaults:
  - _common
  - _self_

name: rk45
rtol: 1.0e-5
atol: 1.0e-5
denoise: true     # one last denoising step to sigma = 0 (Tweedie; Song et al. 2021), 1 more NFE
