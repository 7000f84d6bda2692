# motionlatent.training.fit_gplvm with Adam on mini-batch estimates
# (model=sparse_gplvm_stochastic): each step sees a fresh batch, so the loss is noisy and the
# relative-change stop rarely fires; max_steps bounds the fit.
_target_: motionlatent.training.fit_gplvm
_partial_: true
max_steps: 5000
min_rel_delta: 1.0e-8
patience: 200
enable_progress_bar: false
optimizer:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 0.01
