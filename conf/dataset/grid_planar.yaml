# Fig. 2: 16 x 16 grid, 0.1 m apart, in the planar arm's plane.
_target_: motionlatent.data.synthetic.grid
rows: 16
cols: 16
spacing: 0.1
centre: [1.6, 0.0, 0.0]  # urdf/planar3.urdf task_grid
# Seeds move the grid by up to +-0.05 m per axis and turn it by up to +-0.05 rad.
placement_jitter: 0.05
rotation_jitter: 0.05
seed: ${seed}
