# Dense matching: grid queries in image 1, NN over the dense map of image k; PCK at 1..10 px.
defaults:
  - pck_schema  # capslight.benchmarks.pck: the typed fields and their defaults
  - _self_

thresholds: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
query_step: 16
dense_stride: 4
resize: null  # longer image side the methods see (LightGlue-style preprocessing); null: native size
