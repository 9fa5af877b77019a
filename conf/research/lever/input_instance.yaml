# @package _global_
# Training lever: the backbone reads each image with its channels standardised over its own pixels (invariant to a
# global gain and offset per channel), not the ImageNet-normalised image alone. Most of CAPS's gap to SIFT on
# HPatches' i_leuven is a global brightness change (docs/results/train-long.md).
model:
  input_norm: instance
