# @package _global_
# Item 7: cycle distances of 40 px or more count 0.
supervision:
  cycle_max_px: 40.0
