# @package _global_
# Issue 9's measured ablation: from today's CPU default (the embedded dataset, ResNet-18, 2-core CPU), one job per
# switch toward the authors' implementation (conf/fidelity/<item>.yaml, capslight.config.REFERENCE_SWITCHES), plus
# the baseline (none) and every switch at once (all): 16 jobs x 500 steps, each trained and evaluated on the synth
# test split (MMA@1/3/5 and pose AUC@10, with the caps[coarse] and caps[fine] rows). The summary table, CSV and
# plot come from the sweep aggregation (capslight.training.aggregate, one row per variant) in
# experiments/fidelity/<time>/.
#   capslight-train -m experiment=fidelity data.root=<synth>          # about 16 x 6-8 min on the 2-core CPU
# The issue asks 1500 steps for the three largest effects: run those after the 500-step sweep with
#   capslight-train -m experiment=fidelity trainer.max_steps=1500 trainer.val_check_interval=500 \
#     hydra.sweeper.params.fidelity=none,<item1>,<item2>,<item3>
# (the baseline at 1500 steps too). Not run yet (the sweep is longer than the session that wrote it): see
# docs/reference-differences.md for what has been measured.
defaults:
  - /fidelity: none  # the group each job sets (one job: experiment=fidelity fidelity=<item>)
experiment_name: fidelity
trainer:
  max_steps: 500
  val_check_interval: 250
hydra:
  sweep:
    subdir: ${hydra.job.num}_${hydra.runtime.choices.fidelity}_s${seed}
  sweeper:
    params:
      fidelity: none,matching,std_mode,cycle_path,window,loss_masks,cycle_max,cycle_weights,weight_norm,std_floor,image_side,decoder,pair_batchnorm,query_pruning,test_fine_search,all
