# The CAPS network (Sec. 3.5): ResNet truncated after layer3, coarse 1/16 + fine 1/4 heads, c2f matching.
defaults:
  - backbone: resnet18
coarse_to_fine: true
channels_last: true
matching:
  similarity: correlation
  temperature: 0.1  # descriptors are unit vectors: correlation in [-1, 1] / 0.1
  window_frac: 0.125
  window_center: argmax
  window_impl: auto  # dense | lowmem | auto (dense while B * N * h * w <= window_dense_max_elems)
  window_dense_max_elems: 5000000
