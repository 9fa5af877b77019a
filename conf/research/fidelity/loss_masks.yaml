# @package _global_
# Item 6: the authors' loss masks (capslight.losses.terms); the fine one scales with the window fraction.
supervision:
  masks: reference
  fine_mask_frac: ${model.matching.window_frac}
