# @package _global_
# Item 8: cycle weights 1 / (sigma * sigma_cycle).
supervision:
  cycle_weights: reference
