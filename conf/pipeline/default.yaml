# Roles of the movements and how the new one is made (motionlatent.pipeline.run_pipeline).
# The default is the method issue 12's generalisation benchmark found best
# (docs/results/generalisation.md): the training reaches time-registered to their common
# phase, then a policy fitted to the blend of the held-out movement's two neighbours' latent
# paths, carried to the task-space start and goal (with the default policy,
# discrete_similarity, by a rotation + uniform scale). pipeline=paper is the paper's method.
representative: 0
held_out: 2
# conditioned (blend of the neighbours' latent paths) or representative (the paper's:
# the representative's policy with the neighbours' CP parameters averaged).
interpolation: conditioned
# How the other training movements are reproduced (the modulated column): conditioned (each
# from a policy fitted to the blend of its two nearest other training movements by
# task-space start/goal, itself never seen) or representative (the paper's: the
# representative's policy modulated to each one's start/goal). representative: conditioned
# is better on all 24 reach cells of the benchmark but worse on the bowed parallel_curved
# family, and the keep rule asked for no worse cell (scripts/benchmarks/NOTES.md).
modulation: representative
# true, false or auto (register discrete reaches, not periodic movements).
register_time: auto
# Discrete CPs: start and goal from the task-space endpoints (IK + GPLVM.project) instead of
# the neighbours' latent starts and goals averaged.
interpolate_in_task_space: true
# Periodic policies only: the movements' period (the data set's time units, e.g. s) when it
# is known (each demonstration one cycle); null estimates it from each fitted latent path
# (run_pipeline's `period`).
period: null
