# @package _global_
# Training lever: more texture diversity: procedural textures beside the photographs, and at most 4 pairs from one
# rendered scene (more scenes for the same 1000 pairs), built by `make data-levers`. Validation and test stay
# data.root's, so every lever is scored on the same pairs.
data:
  train_shards: ${data.root}_textures/train/*.h5
