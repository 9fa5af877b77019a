# SuperPoint protocol: at most 1000 keypoints, mutual NN, RANSAC (OpenCV's default 3 px), corner error.
defaults:
  - homography_schema  # capslight.benchmarks.homography: the typed fields and their defaults
  - _self_

epsilons: [1, 3, 5]
max_keypoints: 1000
ransac: opencv
ransac_threshold_px: 3.0
resize: null  # longer image side the methods see (LightGlue-style preprocessing); null: native size
