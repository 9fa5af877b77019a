# @package _global_
# Item 3: std = sqrt(var_x) + sqrt(var_y) in normalised image units.
model:
  matching:
    std_mode: reference
