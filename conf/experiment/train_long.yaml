# @package _global_
# `make train-long` (issue 10): the long CPU recipe, at most ~75 min of training on the 2-core CPU.
# `make train`'s recipe (experiment=cpu_default: the CPU default with issue 9's four winning switches, plus the one
# training lever of issue 10 measured better at the same step count, coarse features at stride 8), for 4.4x its
# steps, with a denser learning curve. The levers measured worse alone (lr 3e-4, the fine-window
# curriculum) stay off; README "Levers" has the table and the long run's curve, experiments/train_long/ its files.
experiment_name: train_long
model:
  coarse_stride: 8
trainer:
  max_steps: 3500
  val_check_interval: 500
evaluation:
  curve_every_n_steps: 250
