# @package _global_
# "Ours w/o reweighting": uniform weights instead of 1/sigma.
ablation:
  name: no_reweight
supervision:
  reweight: false
