# @package _global_
# Item 9: the 1/sigma weights normalised over the whole batch.
supervision:
  weight_norm: batch
