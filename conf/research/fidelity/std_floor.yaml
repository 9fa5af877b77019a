# @package _global_
# Item 10: sigma clamped at 1e-10 (capslight: 1e-3).
supervision:
  std_floor: 1.0e-10
