# @package _global_
# Issue 10 lever: the backbone reads each image with its channels standardised over its own pixels (invariant to a
# global gain and offset per channel), not the ImageNet-normalised image alone. Most of CAPS's gap to SIFT on
# HPatches' i_leuven is a global brightness change (README "make train's recipe, longer").
model:
  input_norm: instance
