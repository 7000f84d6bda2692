# @package _global_
# Planar 3-link arm (urdf/planar3.urdf): position-only IK, 2-D task plane z = 0.
robot:
  _target_: motionlatent.kinematics.Robot.load
  name: planar3
# Impose the robot's default end-effector rotation on every IK target.
fixed_orientation: false
