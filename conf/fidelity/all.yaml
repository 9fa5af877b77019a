# @package _global_
# Every switch toward the authors' implementation at once (capslight.config.REFERENCE_SWITCHES; issue 9). The
# pixel convention (item 2: align_corners=False, border padding for the query descriptors) stays capslight's.
defaults:
  - matching
  - std_mode
  - cycle_path
  - window
  - loss_masks
  - cycle_max
  - cycle_weights
  - weight_norm
  - std_floor
  - image_side
  - decoder
  - pair_batchnorm
  - query_pruning
  - test_fine_search
  - _self_
