# Issue 12's punch leave-one-out (motionlatent.experiments.run_punch_loo): every punch of the
# take held out in turn and synthesised by every method from the others at its own height,
# then punches at new heights checked for plausibility. Writes punch_loo.json / .md (the
# tables of docs/results/punch_loo.md). `name` names the take in the report (default: the
# preset's name).
_target_: motionlatent.experiments.runners.punch_loo_runner
_partial_: true
_convert_: all
methods: [phase_height, paper, conditioned, blend]
# L-BFGS steps per GPLVM fit of `paper` and `conditioned` (phase_height fits its kernel only).
max_steps: 60
name: null
