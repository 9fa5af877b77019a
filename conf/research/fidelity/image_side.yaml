# @package _global_
# Item 11: every pixel loss term divided by the longer image side.
supervision:
  scale_by_image_side: true
