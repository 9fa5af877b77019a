# @package _global_
# Item 15: the authors' loose query pruning (corner/diagonal + depth-range test).
data:
  query_pruning: reference
