# @package _global_
# Sec. 3.2, star: 10 reaches between two quarter circles; reach 5 held out.
defaults:
  - override /runner: trajectories
  - override /robot: puma560
  - override /pipeline: paper   # Table 2 reproduces the paper's method
  - override /dataset: star
  - override /policy: discrete
pipeline:
  representative: 0
  held_out: 5
