# @package _global_
# "Ours w/o cycle": epipolar loss only.
ablation:
  name: no_cycle
supervision:
  w_cycle: 0.0
