# Exhaustive mutual-NN matching + pycolmap verification and incremental mapping (ETH benchmark columns).
defaults:
  - sfm_schema  # capslight.benchmarks.sfm: the typed fields and their defaults
  - _self_

min_num_matches: 15
gt_model: null
seed: 0  # COLMAP's random seed (verification RANSAC, mapper on one thread): repeatable numbers; null: random
# the same matches verified and mapped again at seeds seed+1 .. seed+num_seeds-1; the table adds the mean registered
# images over them (ten photos give 2-10 registered images for the same matches, depending on the seed)
num_seeds: 1
max_runtime_s: null  # COLMAP's cap on each mapping in whole seconds (it keeps the model it has); null: none
resize: null  # longer image side the methods see (LightGlue-style preprocessing); null: native size
merge_px: 2.0  # matcher=caps_soft: a predicted point within merge_px of a keypoint becomes it, the rest merge on a merge_px grid
