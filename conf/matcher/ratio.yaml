# Lowe's ratio test d1 / d2 < ratio on the nearest neighbours, mutual on top by default.
defaults:
  - ratio_schema  # capslight.features.matcher_registry.RatioMatcherConfig
  - _self_

ratio: 0.8
mutual: true
max_distance: null
