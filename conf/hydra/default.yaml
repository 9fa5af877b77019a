# Each run and each multirun job gets its own directory; the job number keeps two jobs that start in the same
# second apart.
run:
  dir: outputs/${task_name}/${experiment_name}/${now:%Y-%m-%d_%H-%M-%S-%f}
sweep:
  dir: experiments/${experiment_name}/${now:%Y-%m-%d_%H-%M-%S}
  subdir: ${hydra.job.num}_${hydra.job.override_dirname}
job:
  chdir: false
  config:
    override_dirname:
      kv_sep: '='
      item_sep: ','
      exclude_keys: [data.root, experiment, trainer.max_steps]
callbacks:
  aggregate:
    _target_: capslight.training.aggregate.AggregateResults
