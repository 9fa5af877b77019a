# @package _global_
# Issue 9 item 1: raw (unnormalised) descriptors and a softmax without temperature, as the authors.
model:
  matching:
    normalize: false
    temperature: 1.0
