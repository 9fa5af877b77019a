# @package _global_
# `make train-real`: learn from real photos. Camera poses from SfM of a real corpus (`capslight-data corpus`:
# scene folders -> per-scene SfM -> shards split by scene, docs/real-corpus.md) are the only supervision, as in the
# paper. The network starts from the weights that ship with the package (trained on the embedded synthetic data,
# capslight.pretrained) and trains on the corpus's training scenes pooled with the embedded training pairs, so it
# meets real textures and lighting without forgetting the synthetic geometry; validation is on the corpus's held-out
# scenes (pose-only: val/epipolar_px), the learning curve and the post-training table on the embedded splits (they
# have depth). `make train-real` then scores the final weights on ../shared/data (make eval-real).
# The alternatives (from scratch on the corpus alone, the corpus alone from the shipped weights) and what has been
# measured of each: docs/results/real.md.
defaults:
  - cpu_default
  - override /supervision: pose
  - _self_
experiment_name: real
init_from: pretrained
data:
  root: data/real  # the out= folder of `capslight-data corpus`
  extra_train_shards: ["data/synth/train/*.h5"]
  test_shards: data/synth/test/*.h5
optim:
  lr: 1.0e-4
curriculum:
  image_size_start: null  # make train's progressive resizing is not this recipe's: it fine-tunes at 192x256 throughout
trainer:
  max_steps: 4000
  val_check_interval: 400
  max_time: "00:01:15:00"  # 75 min of training on the 2-core CPU
evaluation:
  curve_every_n_steps: 400
  curve_shards: data/synth/val/*.h5
  checkpoint: last
