# @package _global_
# The paper's settings, run the authors' way: ResNet-50 with ImageNet weights, 500 queries, batch 6, MegaDepth
# shards, GPU, and every switch toward the authors' implementation at its reference value (conf/fidelity/all.yaml,
# the list capslight.config.REFERENCE_SWITCHES; docs/reference-differences.md has each one and the side-by-side
# check). One difference is kept on purpose: capslight's pixel convention (pixel centres at integers,
# align_corners=False, border padding for the query descriptors) instead of the authors' align_corners=True and
# (w-1)/2 normalisation, an offset of up to half a feature cell (7.5 px at the borders of the coarse map).
defaults:
  - /fidelity: all  # before the overrides (Hydra wants those last)
  - override /model/backbone: resnet50
  - override /data: megadepth
  - override /trainer: gpu
experiment_name: caps_paper
model:
  backbone:
    weights: imagenet
  matching:
    similarity: correlation
    window_frac: 0.125
    window_center: argmax  # the authors' use_nn: the fine window at the coarse nearest neighbour
supervision:
  terms:
    epipolar: 1.0
    cycle: 0.1  # one weight for both levels (the authors' w_cycle_fine is never read)
  reweight: true
  coarse_weight: 1.0
  fine_weight: 1.0
data:
  batch_size: 6
  num_queries: 500
optim:
  lr: 1.0e-4
  lr_step: 80000
  lr_gamma: 0.5
