# Essential matrix by RANSAC from mutual NN; epipolar threshold 1 px (SuperGlue's); accuracy @5/10, AUC @5/10/20.
defaults:
  - pose_schema  # capslight.benchmarks.pose: the typed fields and their defaults
  - _self_

ransac: opencv
ransac_threshold_px: 1.0
resize: null  # longer image side the methods see (LightGlue-style preprocessing); null: native size
