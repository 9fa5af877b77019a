# @package _global_
# Training lever: coarse features at 1/8 (layer3 dilated, same weights): a 30x40 coarse map at 240x320 instead of
# 15x20.
model:
  coarse_stride: 8
