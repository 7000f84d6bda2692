# Discrete DMP with s = 1: the learnt shape keeps its absolute size under modulation.
_target_: motionlatent.dmp.DiscreteDMP
num_basis: 50
a_v: 25.0
scale_forcing: false
