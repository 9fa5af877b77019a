# @package _global_
# Item 16: the test-time fine nearest neighbour over the whole fine map.
model:
  test_fine_search: full
