# D2-Net sparse protocol: all keypoints, mutual NN, no ratio test; MMA at 1..10 px.
defaults:
  - hpatches_schema  # capslight.benchmarks.hpatches: the typed fields and their defaults
  - _self_

thresholds: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
resize: null  # longer image side the methods see (LightGlue-style preprocessing); null: native size
