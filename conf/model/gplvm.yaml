# Plain GPLVM (no prior on the latents), RBF + noise kernel, float64.
_target_: motionlatent.gplvm.GPLVM
_partial_: true
latent_dim: 2
