# CAPS's own matcher (method=caps only): each keypoint of image 0 matched anywhere in image 1 by the network's
# coarse-to-fine soft matching (coarse expectation over the whole image, fine expectation in the window at the coarse
# peak), with sigma = sqrt(total variance) of the fine distribution. Pixels of the given images; null: filter off.
defaults:
  - caps_soft_schema  # capslight.features.matcher_registry.CapsSoftMatcherConfig
  - _self_

sigma_max: null  # keep sigma <= sigma_max px
top_k: null  # then the top_k lowest sigmas
cycle_px: 4.0  # forward-backward check: predicted back from the match, it lands within cycle_px of the query
chunk: 1024  # queries per network matching call
temperature_factor: 0.1  # the test-time softmax temperature as a factor of the network's (< 1: sharper); 1: training's
snap_px: null  # null: the predicted points anywhere in image 1; px: each snapped to image 1's nearest keypoint within it
