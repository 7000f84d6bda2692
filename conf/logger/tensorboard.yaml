# TensorBoard event files in <run dir>/ (tensorboard --logdir outputs/); needs
# pip install "motionlatent[tensorboard]".
tensorboard:
  _target_: motionlatent.training.TensorBoardLogger
  _partial_: true
