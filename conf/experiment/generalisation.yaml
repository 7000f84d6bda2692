# @package _global_
# Issue 12's generalisation benchmark on the PUMA-560 (runner/generalisation.yaml: families,
# variations, seeds, methods, fit steps). Every case generates its own data and fits its own
# latent spaces, so the dataset, model, init, trainer and policy groups are not used; the
# robot and its IK options (fixed end-effector orientation) are. About 20 min on one core
# for the full grid; `runner.seeds=2 runner.families=[parallel_vertical]` for a quick look.
defaults:
  - override /runner: generalisation
  - override /robot: puma560
