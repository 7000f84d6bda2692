# Sec. 3.2: 10 minimum-jerk reaches from a quarter circle of radius 0.5 to one of radius 2,
# scaled by `scale` m per unit into the workspace.
_target_: motionlatent.data.synthetic.star
num_reaches: 10
inner_radius: 0.5
outer_radius: 2.0
scale: 0.15
duration: 1.0
num_steps: 100
centre: [0.3, -0.3, 0.0]
placement_jitter: 0.02
rotation_jitter: 0.1
seed: ${seed}
