# Camera-pose supervision (the paper): epipolar loss + 0.1 x cycle consistency, 1/sigma re-weighting, both levels.
# `name` is a label; `terms` (weights of capslight.losses.terms) alone decide the loss.
name: pose
terms:
  epipolar: 1.0
  cycle: 0.1
reweight: true
