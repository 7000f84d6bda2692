# GPLVM with the GPDM dynamics prior (Wang, Fleet & Hertzmann 2008): a second GP maps
# z_t -> z_{t+1} within each movement; sequence boundaries come from the pipeline.
_target_: motionlatent.gplvm.GPLVM
_partial_: true
latent_dim: 2
prior:
  _target_: motionlatent.gplvm.DynamicsPrior
  weight: 1.0
