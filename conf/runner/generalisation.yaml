# Issue 12's generalisation benchmark (motionlatent.experiments.run_generalisation): for every
# family x variation cell and seed, one movement is held out and synthesised by every method
# from the other demonstrations and its task parameters, scored against the generator's
# ground truth. Writes generalisation.json / .md and one figure per family. Sweep it with
# `motionlatent -m experiment=generalisation runner.families=star,figure8` (one job each) and
# join the jobs' reports with `motionlatent-generalisation --merge <job>/generalisation.json
# ... --out <folder>`.
_target_: motionlatent.experiments.runners.generalisation_runner
_partial_: true
_convert_: all
families: [parallel_vertical, parallel_radial, parallel_long, star, figure8]
variations: [clean, noise_1mm, noise_3mm, velocity_profiles, durations, off_midway]
# A count (seeds 0 .. N-1) or a list of seeds.
seeds: 10
methods: [paper, default, task_ends, similarity, conditioned, registered, pca, task_dmp_ik, joint_dmp,
          blend, nearest]
# L-BFGS steps per GPLVM fit (one fit per case and latent space).
max_steps: 30
