# @package _global_
# Training lever: a wide fine window early (half the fine map), narrowed linearly to the paper's 1/8 by step 250,
# so that more true matches fall inside the window while the coarse level is still poor.
curriculum:
  window_frac_start: 0.5
  steps: 250
