# The score network: a graph network over the objects of a scene (paper, appendix).
name: graph_score
hidden: 128
category_embedding: 16
time_embedding: 64
sigma_min: 0.01
sigma_max: 50.0
eps: 1.0e-3
