# @package _global_
# Training lever: the backbone's layer3 cut to its first block (model.backbone.layer3_blocks=1). At stride 8 the
# dilated layer3 is the costliest stage of the network; one block buys more steps in the same time
# (docs/results/fp32.md).
model:
  backbone:
    layer3_blocks: 1
