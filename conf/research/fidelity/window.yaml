# @package _global_
# Item 5: int(f h) x int(f w) bilinear samples (zero padding) instead of a grid of cells.
model:
  matching:
    window: reference
