# The latent space of a task-space grid (Fig. 2): IK of the grid, a GPLVM on the joint data,
# its reconstruction and topology (motionlatent.pipeline.run_grid).
_target_: motionlatent.experiments.runners.grid_runner
_partial_: true
