# Sparse GPLVM (Titsias' collapsed variational bound, O(N M^2)): for 10^3-10^4+ frames.
# approximation: vfe | dtc | fitc; inducing inputs start at k-means centres of the latents.
_target_: motionlatent.gplvm.SparseGPLVM
_partial_: true
latent_dim: 2
num_inducing: 100
approximation: vfe
learn_inducing: true
inducing_init:
  _target_: motionlatent.gplvm.inducing_kmeans
  _partial_: true
