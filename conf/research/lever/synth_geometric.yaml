# @package _global_
# Training lever: train on pairs with in-plane rotation and scale change (camera roll up to +-30 deg per view, a
# focal factor in [0.8, 1.25] per view; poses and intrinsics exact), built by `make data-levers`. Validation and
# the test split stay data.root's, so every lever is scored on the same pairs.
data:
  train_shards: ${data.root}_geometric/train/*.h5
