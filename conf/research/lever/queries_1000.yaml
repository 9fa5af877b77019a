# @package _global_
# Training lever: 1000 queries per pair instead of the paper's 500 (still 90% at SIFT keypoints).
data:
  num_queries: 1000
