_target_: motionlatent.kinematics.Robot.load
name: puma560
