# Exhaustive mutual-NN matching + pycolmap verification and incremental mapping (ETH benchmark columns).
defaults:
  - sfm_schema  # capslight.benchmarks.sfm: the typed fields and their defaults
  - _self_

min_num_matches: 15
gt_model: null
seed: 0  # COLMAP's random seed (verification RANSAC, mapper on one thread): repeatable numbers; null: random
resize: null  # longer image side the methods see (LightGlue-style preprocessing); null: native size
merge_px: 2.0  # matcher=caps_soft: a predicted point within merge_px of a keypoint becomes it, the rest merge on a merge_px grid
