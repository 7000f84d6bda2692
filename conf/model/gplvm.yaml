# Plain GPLVM (no prior on the latents).
_target_: motionlatent.gplvm.GPLVM
_partial_: true
latent_dim: 2
