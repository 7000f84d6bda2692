# The loss curve of every fit of the run in <run dir>/loss.csv (columns fit, step, train/nll,
# hyperparameters); the app completes the partial with save_dir = the run directory and draws
# loss.png from it. `logger=[csv,tensorboard]` keeps both.
csv:
  _target_: motionlatent.training.CSVLogger
  _partial_: true
  filename: loss.csv
