# Sec. 3.2: straight, parallel minimum-jerk reaches (6 reaches, 0.3 m long, spread 0.3 m) in
# the vertical plane x = 0.62 m, inside the PUMA's verified workspace box (urdf/puma560.urdf).
_target_: motionlatent.data.synthetic.parallel_reaches
num_reaches: 6
spacing: 0.06
length: 0.3
duration: 1.0
num_steps: 100
centre: [0.62, 0.0, -0.05]
plane_axes: [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
placement_jitter: 0.02
rotation_jitter: 0.1
seed: ${seed}
