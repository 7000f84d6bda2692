# @package _global_
# Issue 12's punch leave-one-out on one take (runner/punch_loo.yaml: methods, fit steps),
# the same as `motionlatent-punch-loo` for that take: `motionlatent experiment=punch_loo`
# (the CMU excerpt, about 5 min on one core) or, with the Bandai take in
# $MOTIONLATENT_MOCAP_DIR, `... dataset.path.name=dataset-1_punch_normal_002.bvh
# runner.name=dataset-1_punch_normal_002`. The model, init, trainer and policy groups are
# not used: each method fits its own models.
defaults:
  - override /runner: punch_loo
  - override /dataset: punch_all
