# @package _global_
# Fig. 2, right: PUMA-560, fixed end-effector orientation, 16 x 16 grid 0.027 m apart.
defaults:
  - override /runner: grid
  - override /robot: puma560
  - override /dataset: grid_puma
