# @package _global_
# `make train-real`: learn from real photos. Camera poses from SfM of a real corpus (`capslight-data corpus`:
# scene folders -> per-scene SfM -> shards split by scene, docs/real-corpus.md) are the only supervision, as in the
# paper. The network starts from the weights that ship with the package (trained on the embedded synthetic data,
# capslight.pretrained) and trains on the corpus's training scenes pooled with the embedded training pairs, so it
# meets real textures and lighting without forgetting the synthetic geometry; validation is on the corpus's held-out
# scenes (pose-only: val/epipolar_px), the learning curve and the post-training table on the embedded splits (they
# have depth). `make train-real` then scores the final weights on ../shared/data (make eval-real).
# The rolled-and-zoomed renders of the embedded training scenes (make's data/synth_rotzoom: each view rolled up to
# +-45 deg and zoomed 0.63-1.6x) are pooled in too, and the run is as long as its 75-minute budget allows (max_steps
# sits above what the budget reaches on the 2-core CPU): that pair of changes won over the 4000-step mix without them
# on the synth test split, HPatches, the SfM smoke test and both Strecha scenes with the pyramid, and on HPatches
# steered. The alternatives (from scratch, the corpus alone, no rolled pairs) and what has been measured of each:
# docs/results/real.md.
# `make train-real` then blends the final network half and half with the weights it started from (REAL_BLEND,
# capslight.pretrained.blend_states) and scores the blend: that keeps what the start did well on upright scenes
# (docs/results/real.md#the-blend). A plain capslight-train run of this config stops at the fine-tuned network.
defaults:
  - cpu_default
  - override /supervision: pose
  - _self_
experiment_name: real
init_from: pretrained
data:
  root: data/real  # the out= folder of `capslight-data corpus`
  extra_train_shards: ["data/synth/train/*.h5", "data/synth_rotzoom/train/*.h5"]
  test_shards: data/synth/test/*.h5
optim:
  lr: 1.0e-4
curriculum:
  image_size_start: null  # make train's progressive resizing is not this recipe's: it fine-tunes at 192x256 throughout
trainer:
  max_steps: 12000  # out of the budget's reach on the 2-core CPU: max_time ends the run
  val_check_interval: 400
  max_time: "00:01:15:00"  # 75 min of training on the 2-core CPU
evaluation:
  curve_every_n_steps: 400
  curve_shards: data/synth/val/*.h5
  checkpoint: last
