# Primary config of the motionlatent app: one experiment = robot + task-space data set +
# latent-space model (init, model, trainer) + control policy, run by a runner (runner/: grid,
# trajectories, punch). Presets in experiment/.
defaults:
  - app_schema
  - robot: puma560
  - dataset: parallel
  - init: pca
  - model: gplvm
  - policy: discrete_similarity
  - pipeline: default   # pipeline=paper: the paper's method (Table 2)
  - trainer: default
  - runner: trajectories
  - logger: csv
  - callbacks: null   # e.g. callbacks=checkpoint, callbacks=[checkpoint,progress_log]
  - _self_
  - experiment: null
  - optional local: default
  - override hydra/launcher: joblib

seed: 0
# Intra-op threads per run; why one: motionlatent/threads.py.
threads: 1
# Where IK, the GPLVM fits, the DMPs and decoding run (cpu, cuda, cuda:1); results come
# back to the CPU for plots and files (motionlatent.devices says what runs where).
device: cpu
# Extra keyword arguments of Robot.ik (e.g. weights: [4, 1, 1] for the weighted planar IK).
ik: {}
plots: true
# File format of the run's figures: png (raster), pdf or svg (vector, for papers).
plot_format: png
# movements.gif (+ .mp4 where ffmpeg exists): the arm or skeleton playing demonstrations,
# fitted, modulated and interpolated movements side by side. Off by default: it costs
# about 3-6 s, a third to a half of the default job.
animation: false

hydra:
  job:
    chdir: false
  run:
    # outputs/<experiment>/<time>; without experiment= the default job: outputs/default/.
    dir: outputs/${motionlatent.run_name:${hydra:runtime.choices.experiment}}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    # Jobs are numbered; each job's overrides are in <job>/.hydra/overrides.yaml.
    subdir: ${hydra:job.num}
