# Mutual nearest neighbours of the descriptors (L2; Hamming for ORB): the paper's protocols.
defaults:
  - mnn_schema  # capslight.features.matchers.MNNMatcherConfig: the typed fields and their defaults
  - _self_

mutual: true
ratio: null
max_distance: null
