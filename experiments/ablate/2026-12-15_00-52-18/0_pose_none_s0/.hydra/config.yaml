model:
  backbone:
    name: resnet18
    weights: null
    coarse_dim: 128
    fine_dim: 128
  matching:
    similarity: correlation
    temperature: 0.1
    window_frac: 0.125
    window_center: argmax
    window_impl: auto
    window_dense_max_elems: 5000000
  coarse_to_fine: true
  channels_last: true
supervision:
  name: pose
  w_epipolar: 1.0
  w_cycle: 0.1
  w_gt: 0.0
  w_triplet: 0.0
  reweight: true
  coarse_weight: 1.0
  fine_weight: 1.0
  coarse_mask_px: 32.0
  triplet_margin: 1.0
  triplet_neg_radius_px: 16.0
  triplet_num_neg: 1
ablation:
  name: none
data:
  root: data/synth
  train_shards: ${data.root}/train/*.h5
  val_shards: ${data.root}/val/*.h5
  test_shards: ${data.root}/test/*.h5
  image_size:
  - 240
  - 320
  num_queries: 500
  sift_fraction: 0.9
  batch_size: 4
  num_workers: 0
  color_jitter:
    brightness: 1.0
    contrast: 1.0
    saturation: 1.0
    hue: 0.4
    p: 1.0
  augment: true
  max_bad_fraction: 0.01
  max_val_pairs: null
  max_rotation_deg: null
  depth_rel_tol: 0.05
optim:
  lr: 0.0001
  weight_decay: 0.0
  lr_step: 80000
  lr_gamma: 0.5
trainer:
  accelerator: auto
  devices: 1
  num_nodes: 1
  strategy: auto
  precision: bf16-mixed
  max_steps: 300
  max_epochs: -1
  val_check_interval: 150
  check_val_every_n_epoch: null
  limit_val_batches: 8
  limit_train_batches: 1.0
  log_every_n_steps: 10
  gradient_clip_val: null
  accumulate_grad_batches: 1
  deterministic: false
  fast_dev_run: false
  enable_progress_bar: true
  num_sanity_val_steps: 0
logger:
  name: wandb
  project: capslight
  offline: true
  group: null
  tags: []
  figure_every_n_steps: 500
callbacks:
  checkpoint_monitor: val/epipolar_px
  checkpoint_mode: min
  save_last: true
  save_top_k: 1
  every_n_train_steps: null
  save_on_signal: true
  max_consecutive_nonfinite: 5
paths:
  root_dir: .
  output_dir: ${hydra:runtime.output_dir}
  log_dir: ${paths.output_dir}
evaluation:
  enabled: true
  max_pairs: null
  num_keypoints: 1024
  thresholds:
  - 1.0
  - 3.0
  - 5.0
task_name: train
experiment_name: ablate
seed: 0
ckpt_path: null
train: true
