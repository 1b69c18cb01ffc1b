# The score network: a graph network over the objects of a scene (paper, appendix), and its SDE.
name: graph_score
hidden: 128
category_embedding: 16
time_embedding: 64
fourier_scale: 16.0     # std of the Gaussian-Fourier frequencies of t
sigma_data: 0.5         # spread of the normalised layouts; input scaling c_in = 1/sqrt(sigma^2 + sigma_data^2)
layers: 2               # EdgeConv layers (the paper's 2)
attention_heads: 0      # 0: none; else one self-attention block over the objects after the EdgeConvs
# The yaw in the state (lvdiffusor.diffusion.pose): none (positions only, the paper's model),
# embedded ((cos k yaw, sin k yaw), k the category's symmetry order) or wrapped (k yaw on a circle).
# embedded: chosen on val (docs/diffusion.md, "Embedded or wrapped: the val study"; conf/decisions.yaml).
orientation: embedded
# VE SDE sigma(t) = sigma_min (sigma_max / sigma_min)^t, positions in half-extent units ([-1, 1]).
sigma_min: 0.01
sigma_max: 5.0          # the paper says 50; 5 fits layouts in [-1, 1] better (docs/diffusion.md, sigma_max study)
eps: 1.0e-3             # t ~ U(eps, 1) in the loss; the ODE is solved from t = 1 to eps
