# @package _global_
# "Ours from scratch": no ImageNet initialisation.
ablation:
  name: from_scratch
model:
  backbone:
    weights: null
