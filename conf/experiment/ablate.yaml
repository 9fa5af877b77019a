# @package _global_
# `make ablate`: ablation x supervision on the embedded dataset, CPU-sized. Each job trains and evaluates.
experiment_name: ablate
trainer:
  max_steps: 300
  val_check_interval: 150
hydra:
  sweeper:
    params:
      ablation: none,no_c2f,no_cycle,no_reweight
      supervision: pose,gt_l2
evaluation:
  per_level: false  # one CAPS row per variant keeps the sweep table readable
