# @package _global_
# `make ablate`: ablation x supervision on the embedded dataset, CPU-sized. Each job trains and evaluates.
# The sweep is the product of the params minus `exclude` (hydra/sweeper=filtered, capslight's plugin in
# src/hydra_plugins): gt_l2 has no cycle term, so gt_l2/no_cycle would train the same model as gt_l2/none
# (capslight.config.validate refuses that job anyway). 7 jobs.
defaults:
  - override /hydra/sweeper: filtered
experiment_name: ablate
trainer:
  max_steps: 300
  val_check_interval: 150
hydra:
  sweeper:
    params:
      ablation: none,no_c2f,no_cycle,no_reweight
      supervision: pose,gt_l2
    exclude:
      - {supervision: gt_l2, ablation: no_cycle}
evaluation:
  per_level: false  # one CAPS row per variant keeps the sweep table readable
