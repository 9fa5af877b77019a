# @package _global_
# "Ours w/o c2f": a single fine map searched over the whole image.
ablation:
  name: no_c2f
model:
  coarse_to_fine: false
