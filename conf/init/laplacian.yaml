# Latents initialised by a Laplacian eigenmap (k-NN graph, heat-kernel weights).
_target_: motionlatent.gplvm.init_laplacian
_partial_: true
