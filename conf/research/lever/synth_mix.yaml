# @package _global_
# Training lever: the default training pairs pooled with their rolled-and-zoomed renders (the same scenes and
# cameras, each view rolled by up to +-45 deg about its optical axis and its focal length times 0.63-1.6; poses and
# intrinsics exact): built by `make data-levers` (train split only), half the pairs of a step upright, half not.
# Validation and the test split stay data.root's, so every lever is scored on the same pairs.
data:
  extra_train_shards:
    - ${data.root}_rotzoom/train/*.h5
