# @package _global_
# Item 14: the two images of a pair in separate backbone passes (BatchNorm statistics per image).
model:
  pair_batchnorm: separate
