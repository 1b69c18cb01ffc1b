# Euler's method on the probability-flow ODE, uniform in t from 1 to eps; NFE = steps.
name: euler
steps: 200
