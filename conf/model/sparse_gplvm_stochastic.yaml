# Sparse GPLVM with an explicit q(u), trained on mini-batches (Hensman et al. 2013): for
# N >= 10^5. Pair it with trainer=adam_stochastic (L-BFGS needs a deterministic loss).
_target_: motionlatent.gplvm.StochasticSparseGPLVM
_partial_: true
latent_dim: 2
num_inducing: 100
batch_size: 1000
# q(u) reset to its optimum once per pass over the data: at N = 10^5 (3000 Adam steps) the
# reconstruction nMSE went 0.186 -> 0.098 for 30 % more time (scripts/benchmarks/NOTES.md).
q_update_every: epoch
# > 0: q(u) by natural-gradient steps of this size on each batch, Adam on the rest
# (StochasticSparseGPLVM(natural_gradient_lr=...); scripts/benchmarks/NOTES.md, issue 15).
natural_gradient_lr: 0.0
inducing_init:
  _target_: motionlatent.gplvm.inducing_kmeans
  _partial_: true
