# A log line every `interval` seconds during each fit, even in a terminal (where the
# trainer's default is a tqdm bar).
progress_log:
  _target_: motionlatent.training.ProgressLog
  interval: 5.0
