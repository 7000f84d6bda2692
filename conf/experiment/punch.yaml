# @package _global_
# Sec. 3.3, Fig. 5: three CMU punches (runner/punch.yaml: roles and latent variants). The
# robot is the capture's skeleton (PunchSet.robot; the robot group is not used) and the task
# space the right hand's position. Every variant (plain, dynamics, back-constrained, staged,
# aligned) shares `model`'s options; `model.prior` is the aligned variant's: the staged
# latents with every punch replaced by one shared shape, kept shared by the shape-alignment
# prior. `init` starts the PCA-initialised variants; `pipeline` is not used (the runner names
# the roles by label).
defaults:
  - override /runner: punch
  - override /dataset: punch
  - override /policy: discrete_unscaled
  - override /init: pca
fixed_orientation: false
model:
  # The nMSE weighs every channel by its variance; so does the fit when each channel is
  # scaled to unit variance (unscaled, the two gimbal-locked RightArm channels dominate).
  scale_data: true
  prior:
    - _target_: motionlatent.gplvm.ShapeAlignmentPrior
      weight: 1.0e5
trainer:
  # The NLL keeps creeping down while the noise variance shrinks towards its floor; the
  # latents have settled long before 60 L-BFGS steps (20 iterations each).
  max_steps: 60
