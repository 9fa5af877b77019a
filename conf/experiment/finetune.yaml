# @package _global_
# Fine-tune a trained checkpoint on the pose shards of your own photos (`capslight-data photos`; README "Train on
# your own photos", docs/reference.md "Train on your own photos"):
#   capslight-train experiment=finetune init_from=outputs/.../checkpoints/last.ckpt data.root=PHOTOS_OUT
# Weights only from init_from (a fresh Adam and schedule), camera-pose supervision only (the photos' shards have
# poses and SfM points, no depth), a shorter schedule at a lower learning rate than training from scratch.
defaults:
  - override /supervision: pose
  - override /ablation: none
experiment_name: finetune
init_from: null  # set it: without a checkpoint this trains from random weights (a warning says so)
data:
  root: ???  # the out= folder of `capslight-data photos` (train/ and val/ shards)
  augment: false
optim:
  lr: 3.0e-5  # a third of the from-scratch rate: adapt the descriptor without forgetting what it learnt
  lr_step: 100000  # no decay within the short run
trainer:
  max_steps: 400
  val_check_interval: 100
  limit_val_batches: 4
# The post-training table evaluates the test split with depth ground truth; the photos' shards have neither:
# evaluate with capslight-eval on the benchmarks instead.
evaluation:
  enabled: false
