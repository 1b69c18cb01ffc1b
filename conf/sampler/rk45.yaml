# The paper's solver: scipy RK45 on the probability-flow ODE from t = 1 to eps.
name: rk45
rtol: 1.0e-5
atol: 1.0e-5
