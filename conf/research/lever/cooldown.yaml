# @package _global_
# Training lever: the lr constant, then linearly down to 0 over the last 20% of the run (warm-up, stable, decay),
# by steps or, when trainer.max_time binds first, by the time budget (capslight.training.levers.lr_factor).
optim:
  schedule: cooldown
  cooldown_frac: 0.2
