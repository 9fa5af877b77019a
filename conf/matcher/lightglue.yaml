# LightGlue (kornia) with the weights of the peers extra, for method=disk or method=aliked (their own keypoints).
defaults:
  - lightglue_schema  # capslight.features.matcher_registry.LightGlueMatcherConfig
  - _self_

features: null  # disk | aliked; null: the method's own
weights: null  # null: the file shipped by the peers extra
filter_threshold: 0.1
depth_confidence: 0.95
width_confidence: 0.99
