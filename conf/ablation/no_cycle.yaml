# @package _global_
# "Ours w/o cycle": epipolar loss only. Refused (capslight.config.validate) with a supervision that has no cycle
# term, where it would train the unablated model.
ablation:
  name: no_cycle
  drop_terms: [cycle]
