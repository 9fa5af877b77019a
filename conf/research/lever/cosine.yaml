# @package _global_
# Training lever: linear warm-up over 10% of the run, then cosine decay to 0 at trainer.max_steps.
optim:
  schedule: cosine
  warmup_steps: 50
