# @package _global_
# Training lever: an exponential moving average of the weights (evaluated, validated and checkpointed). 0.99 is
# an averaging window of ~100 steps, short enough for a 500-step run.
optim:
  ema_decay: 0.99
