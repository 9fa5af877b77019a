# @package _global_
# The fidelity sweep (docs/results/fidelity.md): from the research baseline
# (conf/research/baseline/capslight_values.yaml: the embedded dataset, ResNet-18, 2-core CPU), one job per switch
# toward the authors' implementation (conf/research/fidelity/<item>.yaml, capslight.config.REFERENCE_SWITCHES),
# plus the baseline (none) and every switch at once (all): 16 jobs x 500 steps, each trained and evaluated on the
# synth test split (MMA@1/3/5 and pose AUC@10, with the caps[coarse] and caps[fine] rows). The summary table, CSV
# and plot come from the sweep aggregation (capslight.training.aggregate, one row per variant) in
# experiments/fidelity/<time>/.
#   capslight-train -m research=fidelity data.root=<synth>   # make fidelity; 16 jobs, 8-10 min each at one thread
#                                                            # (decoder ~20 min, all ~28 min)
# The three largest effects at 1500 steps: resume their 500-step jobs (the schedule is constant, so that continues
# the same run), e.g.
#   capslight-train -m research=fidelity hydra.sweeper.params.research/fidelity=<item> trainer.max_steps=1500 \
#     ckpt_path=<sweep>/<item>_s0/checkpoints/last.ckpt hydra.sweep.dir=<sweep>_1500
# and aggregate both: python -m capslight.training.aggregate 'sweeps=[<sweep>,<sweep>_1500]' out=<dir>.
# Recorded: docs/results/fidelity.md, experiments/fidelity/2026-12-15-a19512b-xeon/.
defaults:
  - /research/baseline: capslight_values  # the config the sweep's recorded table was measured from
  - /research/fidelity: none  # the group each job sets (one job: research=fidelity research/fidelity=<item>)
experiment_name: fidelity
trainer:
  max_steps: 500
  val_check_interval: 250
hydra:
  sweep:
    subdir: ${hydra.job.num}_${hydra.runtime.choices.research/fidelity}_s${seed}
  sweeper:
    params:
      research/fidelity: none,matching,std_mode,cycle_path,window,loss_masks,cycle_max,cycle_weights,weight_norm,std_floor,image_side,decoder,pair_batchnorm,query_pruning,test_fine_search,all
