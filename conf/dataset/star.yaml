# Sec. 3.2: 10 minimum-jerk reaches from a quarter circle of radius 0.5 to one of radius 2,
# scaled by 0.15 m per unit (radii 0.075 m and 0.3 m) into the plane x = 0.62 m.
_target_: motionlatent.data.synthetic.star
num_reaches: 10
inner_radius: 0.5
outer_radius: 2.0
scale: 0.15
duration: 1.0
num_steps: 100
centre: [0.62, -0.15, -0.15]
plane_axes: [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
placement_jitter: 0.02
rotation_jitter: 0.1
seed: ${seed}
