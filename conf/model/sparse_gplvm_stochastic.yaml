# Sparse GPLVM with an explicit q(u), trained on mini-batches (Hensman et al. 2013): for
# N >= 10^5. Pair it with trainer=adam_stochastic (L-BFGS needs a deterministic loss).
_target_: motionlatent.gplvm.StochasticSparseGPLVM
_partial_: true
latent_dim: 2
num_inducing: 100
batch_size: 1000
# q(u) by natural-gradient steps of 0.1 on each batch, Adam on the latents, inducing inputs
# and hyperparameters: at N = 10^5 and 300 s of CPU the reconstruction nMSE was 0.034 against
# 0.041 for Adam on q(u) with an analytic reset once per epoch, which this replaces
# (q_update_every: epoch; scripts/benchmarks/NOTES.md, issue 15: natural gradients).
q_update_every: 0
natural_gradient_lr: 0.1
inducing_init:
  _target_: motionlatent.gplvm.inducing_kmeans
  _partial_: true
