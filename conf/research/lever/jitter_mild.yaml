# @package _global_
# Training lever: a milder colour jitter than the paper's (conf/data/color_jitter/mild.yaml's values).
data:
  augment: true
  color_jitter:
    brightness: 0.3
    contrast: 0.3
    saturation: 0.3
    hue: 0.05
    p: 0.8
