# @package _global_
# Training lever: 3x the paper's Adam learning rate (a short CPU run takes few steps).
optim:
  lr: 3.0e-4
