# Resumable checkpoints (last.ckpt, best.ckpt) of the fits in <run dir>/ every 10 steps
# (dirpath null: the trainer's default_root_dir, which the app sets to the run directory).
checkpoint:
  _target_: motionlatent.training.ModelCheckpoint
  dirpath: null
  every_n_steps: 10
