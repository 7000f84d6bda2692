# GPLVM with a unit Gaussian prior on the latents (MAP latents stay near the origin).
_target_: motionlatent.gplvm.GPLVM
_partial_: true
latent_dim: 2
prior:
  _target_: motionlatent.gplvm.GaussianPrior
  variance: 1.0
