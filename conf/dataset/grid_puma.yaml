# Fig. 2: 16 x 16 grid, 0.027 m apart, in the plane z = 0 in front of the PUMA.
_target_: motionlatent.data.synthetic.grid
rows: 16
cols: 16
spacing: 0.027
centre: [0.62, 0.0, 0.0]  # urdf/puma560.urdf task_grid
# Seeds move the grid by up to +-0.01 m per axis and turn it by up to +-0.05 rad.
placement_jitter: 0.01
rotation_jitter: 0.05
seed: ${seed}
