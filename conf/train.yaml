# Primary config of `capslight-train`. The schema (capslight.config.TrainConfig) comes first, so every group below
# is merged into typed dataclasses: an unknown key or a wrong type fails at compose time.
defaults:
  - train_schema
  - model: caps
  - supervision: pose
  - ablation: none
  - data: synth
  - trainer: cpu
  - logger: wandb
  - callbacks: default
  - paths: default
  - hydra: default
  - experiment: null
  - research: null  # the research sweeps (conf/research/: research=levers, research=fidelity)
  - debug: null
  - _self_

task_name: train
seed: 0
optimized_metric: caps/mma@3  # what capslight-train returns to a Hydra sweeper (a key of the evaluation's metrics)
