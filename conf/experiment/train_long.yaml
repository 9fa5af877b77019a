# @package _global_
# `make train-long` (issue 10): the long CPU recipe, at most ~75 min of training on the 2-core CPU.
# Until the levers of issue 10 (lr warm-up/cosine `optim.schedule`, `optim.ema_decay`, the fine-window
# `curriculum`, more queries, stride-8 coarse features, ...) have been measured against the same baseline, this is
# the current default recipe (conf/experiment/cpu_default.yaml's settings) with 6x its steps and a denser learning
# curve: the levers stay at their defaults (off) here, and each is one override away, e.g.
#   make train-long ARGS="optim.schedule=cosine optim.warmup_steps=200 optim.ema_decay=0.999"
# 3000 steps at ~1.35 s/step (conf/trainer/cpu.yaml) are ~68 min of training, plus the validations, the curve
# points (~25 in all) and the post-training evaluation.
experiment_name: train_long
trainer:
  max_steps: 3000
  val_check_interval: 500
evaluation:
  curve_every_n_steps: 250
