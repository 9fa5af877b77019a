# @package _global_
# Training lever: the default build's training pairs (the same scenes, cameras and pairs) with a stronger brightness
# change between the views: each view's radiance times an exposure factor in 0.2-1 (log-uniform) before the
# per-view gain, gamma, tint, blur and noise; built by `make data-levers` (train split only). The real
# illumination sequence (HPatches' i_leuven: each image darker than the one before) is where the upright recipe
# loses most to SIFT after the rotations. Validation and test stay data.root's, so every lever is scored on the
# same pairs.
data:
  train_shards: ${data.root}_exposure/train/*.h5
