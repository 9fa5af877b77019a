# @package _global_
# Item 4: the coarse cycle starts at the coarse peak, the fine cycle window is centred on the query.
model:
  matching:
    cycle: reference
