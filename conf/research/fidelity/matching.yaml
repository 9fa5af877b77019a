# @package _global_
# Item 1 of docs/reference-differences.md: raw (unnormalised) descriptors and a softmax without temperature, as
# the authors.
model:
  matching:
    normalize: false
    temperature: 1.0
