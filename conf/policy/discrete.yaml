# Discrete DMP, forcing term scaled by (g - z0) (Ijspeert et al.; METHOD.md's default).
_target_: motionlatent.dmp.DiscreteDMP
num_basis: 50
a_v: 25.0
scale_forcing: true
