# @package _global_
# Every switch of the fidelity sweep toward the authors' implementation at once
# (capslight.config.REFERENCE_SWITCHES). The pixel convention (item 2) and the later differences
# (capslight.config.PAPER_SWITCHES) stay capslight's here, so that the sweep (research=fidelity) reproduces its
# table; experiment=caps_paper sets them on top.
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
