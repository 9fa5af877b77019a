# @package _global_
# Training lever for the long run, which overfits the default build's 1000 training pairs from nine photographs:
# 4000 training pairs with procedural textures beside the photographs, at most 4 pairs per rendered scene (about
# 1000 scenes), built by `make data-levers` (train split only). Validation and test stay data.root's, so every lever
# is scored on the same pairs.
data:
  train_shards: ${data.root}_large/train/*.h5
