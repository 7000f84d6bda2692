# Back-constrained GPLVM (Lawrence & Quinonero-Candela 2006): latents are a kernel
# regression of the data, so nearby data stay nearby in latent space.
_target_: motionlatent.gplvm.GPLVM
_partial_: true
latent_dim: 2
back_constraint:
  _target_: motionlatent.gplvm.KernelBackConstraint
