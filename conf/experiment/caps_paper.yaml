# @package _global_
# The paper's settings, run the authors' way: ResNet-50 with their ImageNet weights (V1), 500 queries, batch 6,
# MegaDepth shards, GPU in fp32, and every switch toward the authors' implementation at its reference value: the
# fidelity sweep's (conf/research/fidelity/all.yaml, capslight.config.REFERENCE_SWITCHES) and the later differences
# (capslight.config.PAPER_SWITCHES: their pixel convention, one-pass variance, V1 weights, fp32, NCHW, the loss's
# norm guards). docs/reference-differences.md has each one, the side-by-side check and what stays different (the
# data pipeline: query sampling, colour-jitter implementation; convert with pixel_offset=0 for their intrinsics).
defaults:
  - /research/fidelity: all  # before the overrides (Hydra wants those last)
  - override /model/backbone: resnet50
  - override /data: megadepth
  - override /trainer: gpu
experiment_name: caps_paper
model:
  backbone:
    weights: imagenet_v1  # torchvision 0.2.2's pretrained=True (the authors'); "imagenet" would be V2
  matching:
    similarity: correlation
    window_frac: 0.125
    window_center: argmax  # the authors' use_nn: the fine window at the coarse nearest neighbour
    variance: one_pass  # their E[u^2] - E[u]^2: in fp32 the std of a sharp match is rounding noise, as theirs
  pixel_convention: reference  # align_corners=True, (w-1)/2 normalisation, zero padding, decoder up-sampling
  channels_last: false
supervision:
  terms:
    epipolar: 1.0
    cycle: 0.1  # one weight for both levels (the authors' w_cycle_fine is never read)
  reweight: true
  coarse_weight: 1.0
  fine_weight: 1.0
  norm_guard: reference  # their clamp of the epipolar line's normal and plain cycle norm
data:
  batch_size: 6
  num_queries: 500
optim:
  lr: 1.0e-4
  lr_step: 80000
  lr_gamma: 0.5
trainer:
  precision: 32-true  # the authors trained in fp32 (trainer/gpu.yaml's auto would pick bf16-mixed)
