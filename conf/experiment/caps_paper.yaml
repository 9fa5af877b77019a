# @package _global_
# The paper's settings: ResNet-50 with ImageNet weights, 500 queries, batch 6, MegaDepth shards, GPU.
defaults:
  - override /model/backbone: resnet50
  - override /data: megadepth
  - override /trainer: gpu
experiment_name: caps_paper
model:
  backbone:
    weights: imagenet
data:
  batch_size: 6
  num_queries: 500
optim:
  lr: 1.0e-4
  lr_step: 80000
  lr_gamma: 0.5
