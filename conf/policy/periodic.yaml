_target_: motionlatent.dmp.PeriodicDMP
num_basis: 30
