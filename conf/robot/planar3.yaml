_target_: motionlatent.kinematics.Robot.load
name: planar3
