# motionlatent.training.fit_gplvm with its options: full-batch L-BFGS (strong Wolfe) until the
# relative NLL change stays below min_rel_delta for `patience` steps.
_target_: motionlatent.training.fit_gplvm
_partial_: true
max_steps: 500
min_rel_delta: 1.0e-9
patience: 3
# A wall-time budget in seconds for the fit (coarse fit included); null: none. A fit that
# runs out of it before its plateau warns, like one stopped at max_steps.
max_time_s: null
# null: a tqdm bar in a terminal, else a log line every 10 s; true / false force it.
enable_progress_bar: null
# >1 preconditions the kernel hyperparameters (GPLVMLitModule): faster fits of plain
# manifolds, but a worse punch fit.
hyperparameter_scale: 1.0
