# @package _global_
# Fig. 2, middle: planar 3-link arm, weighted IK (first joint's deviation weighted 4x).
defaults:
  - override /runner: grid
  - override /robot: planar3
  - override /dataset: grid_planar
ik:
  weights: [4.0, 1.0, 1.0]
