# @package _global_
# Table 2, parallel: 6 straight minimum-jerk reaches; CP fitted on reach 0, modulated to the
# others, reach 2 held out and interpolated between reaches 1 and 3.
defaults:
  - override /runner: trajectories
  - override /robot: puma560
  - override /pipeline: paper   # Table 2 reproduces the paper's method
  - override /dataset: parallel
  - override /policy: discrete
pipeline:
  representative: 0
  held_out: 2
