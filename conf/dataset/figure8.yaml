# Sec. 3.3: figure-8s for A = 0.1, 0.2, 0.3 (the paper's metres) scaled by one factor 0.6
# (largest A = 0.18 m) into the vertical plane x = 0.62 m: the paper's A = 0.3 m does not fit
# the PUMA's right-handed elbow-up workspace at the fixed orientation.
_target_: motionlatent.data.synthetic.figure8
amplitudes: [0.1, 0.2, 0.3]
scale: 0.6
num_periods: 1.0
num_steps: 200
centre: [0.62, 0.0, -0.05]
plane_axes: [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
placement_jitter: 0.02
rotation_jitter: 0.1
seed: ${seed}
