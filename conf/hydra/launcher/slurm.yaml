# SLURM through submitit (pip install "motionlatent[cluster]"): hydra/launcher=slurm -m ...
defaults:
  - submitit_slurm

timeout_min: 60
cpus_per_task: 2
mem_gb: 8
tasks_per_node: 1
partition: null
