# @package _global_
# Fig. 2, left: planar 3-link arm, standard IK (W = I), 16 x 16 grid 0.1 m apart.
defaults:
  - override /runner: grid
  - override /robot: planar3
  - override /dataset: grid_planar
ik:
  weights: [1.0, 1.0, 1.0]
