hydra:
  run:
    dir: outputs/${task_name}/${experiment_name}/${now:%Y-%m-%d_%H-%M-%S-%f}
  sweep:
    dir: experiments/ablate/2026-12-15_00-52-18
    subdir: ${hydra.job.num}_${supervision.name}_${ablation.name}_s${seed}
  launcher:
    _target_: hydra._internal.core_plugins.basic_launcher.BasicLauncher
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params:
      ablation: none,no_c2f,no_cycle,no_reweight
      supervision: pose,gt_l2
  help:
    app_name: ${hydra.job.name}
    header: '${hydra.help.app_name} is powered by Hydra.

      '
    footer: 'Powered by Hydra (https://hydra.cc)

      Use --hydra-help to view Hydra specific help

      '
    template: '${hydra.help.header}

      == Configuration groups ==

      Compose your configuration from those groups (group=option)


      $APP_CONFIG_GROUPS


      == Config ==

      Override anything in the config (foo.bar=value)


      $CONFIG


      ${hydra.help.footer}

      '
  hydra_help:
    template: 'Hydra (${hydra.runtime.version})

      See https://hydra.cc for more info.


      == Flags ==

      $FLAGS_HELP


      == Configuration groups ==

      Compose your configuration from those groups (For example, append hydra/job_logging=disabled
      to command line)


      $HYDRA_CONFIG_GROUPS


      Use ''--cfg hydra'' to Show the Hydra config.

      '
    hydra_help: ???
  hydra_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][HYDRA] %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
    root:
      level: INFO
      handlers:
      - console
    loggers:
      logging_example:
        level: DEBUG
    disable_existing_loggers: false
  job_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
      file:
        class: logging.FileHandler
        formatter: simple
        filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
    root:
      level: INFO
      handlers:
      - console
      - file
    disable_existing_loggers: false
  env: {}
  mode: MULTIRUN
  searchpath: []
  callbacks:
    aggregate:
      _target_: capslight.training.aggregate.AggregateResults
  output_subdir: .hydra
  overrides:
    hydra:
    - hydra.sweep.dir=experiments/ablate/2026-12-15_00-52-18
    - hydra.mode=MULTIRUN
    task:
    - experiment=ablate
    - data.root=data/synth
    - ablation=no_c2f,no_cycle,no_reweight
  job:
    name: train
    chdir: false
    override_dirname: ablation=no_c2f,no_cycle,no_reweight,data.root=data/synth,experiment=ablate
    id: ???
    num: ???
    config_name: train
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys: []
  runtime:
    version: 1.3.8
    version_base: '1.3'
    cwd: <clone-main>
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: <clone-main>/conf
      schema: file
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: ???
    choices:
      debug: null
      experiment: ablate
      hydra: default
      paths: default
      callbacks: default
      logger: wandb
      trainer: cpu
      data: synth
      ablation: none
      supervision: pose
      model: caps
      model/backbone: resnet18
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: default
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: basic
      hydra/output: default
  verbose: false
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
  per_level: false
task_name: train
experiment_name: ablate
seed: 0
ckpt_path: null
train: true
