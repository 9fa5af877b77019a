# @package _global_
# One train and one val batch, no logger side effects beyond the run dir.
trainer:
  fast_dev_run: true
  enable_progress_bar: false
logger:
  name: csv
data:
  num_queries: 64
  batch_size: 2
evaluation:
  enabled: false
