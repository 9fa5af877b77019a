# @package _global_
# Training lever: coarse features at 1/8 read from the decoder's stride-8 map (layer3 keeps stride 16), a cheaper
# stride 8 than conf/research/lever/stride8.yaml's dilated layer3 (models/backbone.py, "Coarse source").
model:
  coarse_stride: 8
  coarse_source: decoder
