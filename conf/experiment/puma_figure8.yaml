# @package _global_
# Table 2, figure-8: periodic CPs fitted for A = 0.3, modulated to A = 0.1, and A = 0.2 held
# out and interpolated (amplitude and baseline averaged between its neighbours).
defaults:
  - override /runner: trajectories
  - override /robot: puma560
  - override /pipeline: paper   # Table 2 reproduces the paper's method
  - override /dataset: figure8
  - override /policy: periodic
pipeline:
  representative: 2
  held_out: 1
