# Each run and each multirun job gets its own directory; the job number keeps two jobs that start in the same
# second apart.
run:
  dir: outputs/${task_name}/${experiment_name}/${now:%Y-%m-%d_%H-%M-%S-%f}
sweep:
  dir: experiments/${experiment_name}/${now:%Y-%m-%d_%H-%M-%S}
  subdir: ${hydra.job.num}_${supervision.name}_${ablation.name}_s${seed}
job:
  chdir: false
callbacks:
  aggregate:
    _target_: capslight.training.aggregate.AggregateResults
  # before Hydra writes .hydra/ and the log file: a run folder that holds another run stays as it was
  run_dir_guard:
    _target_: capslight.training.resume.RunDirGuard
