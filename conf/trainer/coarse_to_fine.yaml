# The default trainer with coarse_stride: copies of the model on every 50th and every 10th
# point of each sequence are fitted first, the coarsest from the model's start, each next one
# (and the full fit) from the one before (hyperparameters, inducing inputs, each point's
# latent from its nearest coarser point in data space). For sparse models on 10^4+ frames
# (model=sparse_gplvm): the 50th points must be at least as many as the inducing inputs
# (N >= 5000 at M = 100; else trainer.coarse_stride=10, one level). On the skeleton benchmark
# (N = 10^4, M = 100, one thread) it passed GPy's 600 s bound after 32 s of CPU (a single
# stride-10 level: 40 s) and stood at -4.38e5 after 60 s against -3.87e5, nMSE 0.0153
# against 0.0173 after 150 s (scripts/benchmarks/NOTES.md, fifth pass).
defaults:
  - default
  - _self_

coarse_stride: [50, 10]
