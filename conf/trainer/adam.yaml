# motionlatent.training.fit_gplvm with Adam instead of L-BFGS (e.g. for very large N or noisy
# objectives).
_target_: motionlatent.training.fit_gplvm
_partial_: true
max_steps: 3000
min_rel_delta: 1.0e-8
patience: 50
# null: a tqdm bar in a terminal, else a log line every 10 s; true / false force it.
enable_progress_bar: null
optimizer:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 0.01
