# @package data
# A milder photometric jitter than the paper's (brightness/contrast/saturation 1, hue 0.4: the schema default,
# which halved what a 500-step CPU run learns on the embedded data, see conf/data/synth.yaml). Turns the jitter on:
#   capslight-train +data/color_jitter=mild
# (the lever jitter_mild, conf/research/lever/jitter_mild.yaml; measured in docs/results/levers.md)
augment: true
color_jitter:
  brightness: 0.3
  contrast: 0.3
  saturation: 0.3
  hue: 0.05
  p: 0.8
