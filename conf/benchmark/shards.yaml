# capslight shards with depth: SIFT keypoints, every method describes the same points; MMA @1/3/5 px + pose.
defaults:
  - shards_schema  # capslight.benchmarks.shard_pairs: the typed fields and their defaults
  - _self_

thresholds: [1, 3, 5]
num_keypoints: 1024
resize: null  # longer image side the methods see (LightGlue-style preprocessing); null: native size
