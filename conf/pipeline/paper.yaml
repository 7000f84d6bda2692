# @package _global_
# The paper's method (Bitzer et al. 2008; Table 2): one policy fitted to the representative
# movement, with the forcing term scaled by g - z0 per axis (policy: discrete), modulated
# with its neighbours' CP parameters averaged; no time registration. Start and goal of the
# new reach come from the task-space endpoints as before issue 12 (the Table 2 presets'
# numbers are unchanged). An experiment preset's own policy (puma_figure8: periodic) wins.
defaults:
  - /pipeline/default@pipeline
  - override /policy: discrete
  - _self_
pipeline:
  interpolation: representative
  modulation: representative
  register_time: false
