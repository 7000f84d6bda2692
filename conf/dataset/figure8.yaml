# Sec. 3.3: figure-8s for A = 0.1, 0.2, 0.3 (paper's units) scaled by one factor into the
# PUMA's workspace at the fixed end-effector orientation.
_target_: motionlatent.data.synthetic.figure8
amplitudes: [0.1, 0.2, 0.3]
scale: 0.5
num_periods: 1.0
num_steps: 200
centre: [0.45, -0.15, 0.0]
plane_axes: [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
placement_jitter: 0.02
rotation_jitter: 0.1
seed: ${seed}
