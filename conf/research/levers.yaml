# @package _global_
# The lever sweep (docs/results/levers.md): from the research baseline (conf/research/baseline/capslight_values.yaml),
# one training lever at a time (conf/research/lever/<name>.yaml), the same run length, validation and evaluation as
# research=fidelity, so its `none` job is the fidelity sweep's baseline.
#   make data-levers                                          # the datasets the synth_* levers train on
#   capslight-train -m research=levers data.root=data/synth   # make levers; 18 jobs x ~9 min at one thread each
# One job: research=levers research/lever=<name>. 1500-step rows: trainer.max_steps=1500 (or resume a 500-step job:
# ckpt_path=<job>/checkpoints/last.ckpt, which continues bit-identically for the levers whose schedule does not
# depend on max_steps).
defaults:
  - /research/baseline: capslight_values  # the config the sweep's recorded table was measured from
  - /research/lever: none
experiment_name: levers
trainer:
  max_steps: 500
  val_check_interval: 250
hydra:
  sweep:
    subdir: ${hydra.job.num}_${hydra.runtime.choices.research/lever}_s${seed}
  sweeper:
    params:
      research/lever: none,lr_3e-4,cosine,cooldown,ema,curriculum,stride8,stride8_decoder,jitter_mild,queries_1000,synth_geometric,synth_textures,synth_large,synth_mix,synth_exposure,input_instance,layer3_one,progressive
