# Latents initialised by PCA of the (normalised) data.
_target_: motionlatent.gplvm.init_pca
_partial_: true
