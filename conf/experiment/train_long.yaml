# @package _global_
# `make train-long` (issue 10): the long CPU recipe, 3500 steps: ~43 min of training on the quiet 2-core CPU (the
# issue allows 75, but more steps overfit the embedded data: README "Toward SIFT").
# `make train`'s recipe (experiment=cpu_default, composed first: the CPU default with issue 9's four winning
# switches plus issue 10's two winning levers, stride-8 coarse features and an EMA of the weights) at the batch of 4
# pairs and the 240x320 it was measured at (make train's batch 2 at 192x256 won per second on short runs; not
# measured long), 3500 steps, with a denser learning curve. The levers measured worse (lr 3e-4, the fine-window
# curriculum, rotated/zoomed training pairs in the long run too) stay off; README "Toward SIFT" has the tables and
# the long run's curve, experiments/train_long/ its files. The test-time descriptor's coarse weight 0.75 comes
# with cpu_default (chosen on make-train-length checkpoints); the README's long runs were scored at the paper's
# weight 1, which the results table keeps as the row caps[w=1].
defaults:
  - cpu_default
  - _self_
experiment_name: train_long
data:
  # what the long runs were measured at (make train's batch 2 and 192x256 won per second on short runs; neither is
  # measured long)
  batch_size: 4
  image_size: [240, 320]
trainer:
  max_steps: 3500
  val_check_interval: 500
  max_time: "00:01:15:00"  # the issue's 75 min of training; the Xeon needs ~43 (a slower CPU stops earlier)
evaluation:
  curve_every_n_steps: 250
