# The default trainer with coarse_stride: a copy of the model on every 10th point of each
# sequence is fitted first and the full fit starts from it (hyperparameters, inducing
# inputs, each point's latent from its nearest coarse point in data space). For sparse
# models on 10^4+ frames (model=sparse_gplvm): on the skeleton benchmark (N = 10^4, M = 100)
# it reached the bound of a 240 s plain fit (144 s of CPU) after 45 s of CPU and ended lower
# in the same 240 s (scripts/benchmarks/NOTES.md).
defaults:
  - default
  - _self_

coarse_stride: 10
