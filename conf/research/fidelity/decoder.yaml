# @package _global_
# Item 13: the authors' decoder (conv+bias+BN+ELU, up-sample then 3x3 conv, BN+ELU heads).
model:
  decoder: reference
