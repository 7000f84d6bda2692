# Ray through hydra-ray-launcher (pip install "motionlatent[ray]"): hydra/launcher=ray -m ...
# With address null each sweep starts a local Ray instance (ray.init()) on this machine; for
# a running cluster give its address: hydra.launcher.ray.init.address=ray://<head>:10001
# (or "auto" on a cluster node). One job per CPU: the app runs each job on `threads` threads.
# Self-contained (it shadows the plugin's own `ray` config, which has the same fields).
_target_: hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher
ray:
  init:
    address: null
    num_cpus: null
    include_dashboard: false
  remote:
    num_cpus: 1
