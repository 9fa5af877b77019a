# @package _global_
ablation:
  name: none
