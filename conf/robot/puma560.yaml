# @package _global_
# PUMA-560 (urdf/puma560.urdf); the experiments fix the end-effector rotation to the one of
# the default pose q* (tool pointing down), as in the paper.
robot:
  _target_: motionlatent.kinematics.Robot.load
  name: puma560
fixed_orientation: true
