# @package _global_
# Training lever: progressive resizing. The first 63% of the steps (or of trainer.max_time, whichever comes first)
# train on 144x192 images, cheaper steps; data.image_size from then on (docs/results/fp32.md). 315 of the lever
# sweep's 500 steps.
curriculum:
  image_size_start: [144, 192]
  image_size_switch_step: 315
