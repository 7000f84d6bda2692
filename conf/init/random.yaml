# Latents drawn at random (seeded).
_target_: motionlatent.gplvm.init_random
_partial_: true
seed: ${seed}
