# The seven steps on task-space movements (Table 2; motionlatent.pipeline.run_pipeline). The
# movements' roles and the interpolation options are the run-level `pipeline` keys
# (conf/pipeline/), so `pipeline.held_out=3` still works.
_target_: motionlatent.experiments.runners.trajectory_runner
_partial_: true
representative: ${pipeline.representative}
held_out: ${pipeline.held_out}
interpolation: ${pipeline.interpolation}
modulation: ${pipeline.modulation}
register_time: ${pipeline.register_time}
interpolate_in_task_space: ${pipeline.interpolate_in_task_space}
period: ${pipeline.period}
