# Primary config of the motionlatent app: one experiment = robot + task-space data set +
# latent-space model (init, model, trainer) + control policy, run by a runner (runner/: grid,
# trajectories, punch). Presets in experiment/.
defaults:
  - app_schema
  - robot: puma560
  - dataset: parallel
  - init: pca
  - model: gplvm
  - policy: discrete
  - trainer: default
  - runner: trajectories
  - _self_
  - experiment: null
  - optional local: default
  - override hydra/launcher: joblib

seed: 0
# Intra-op threads per run; why one: motionlatent/threads.py.
threads: 1
# Extra keyword arguments of Robot.ik (e.g. weights: [4, 1, 1] for the weighted planar IK).
ik: {}
pipeline:
  representative: 0
  held_out: 2
  interpolate_in_task_space: true
plots: true

hydra:
  job:
    chdir: false
  run:
    dir: outputs/${hydra:runtime.choices.experiment}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra:job.num}_${hydra:job.override_dirname}
