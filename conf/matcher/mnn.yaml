# Mutual nearest neighbours of the descriptors (L2; Hamming for ORB): the paper's protocols. Its ratio test and
# distance cap are method.ratio / method.max_distance (null: off).
defaults:
  - mnn_schema  # capslight.features.matcher_registry.MNNMatcherConfig
  - _self_
