# Full-batch L-BFGS with a strong-Wolfe line search until the NLL plateaus.
max_steps: 500
