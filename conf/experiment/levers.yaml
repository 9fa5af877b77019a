# @package _global_
# The lever sweep (docs/results/levers.md): from the CPU default, one training lever at a time
# (conf/lever/<name>.yaml), the same run length, validation and evaluation as experiment=fidelity, so its `none`
# job is the fidelity sweep's baseline.
#   make data-levers                                           # the datasets the synth_* levers train on
#   capslight-train -m experiment=levers data.root=data/synth  # 15 jobs x ~9 min at one thread each (the Xeon)
# 1500-step rows: trainer.max_steps=1500 (or resume a 500-step job: ckpt_path=<job>/checkpoints/last.ckpt, which
# continues bit-identically for the levers whose schedule does not depend on max_steps).
defaults:
  - /sweep_baseline: a19512b  # the CPU default the sweep was measured from
  - /lever: none
experiment_name: levers
trainer:
  max_steps: 500
  val_check_interval: 250
hydra:
  sweep:
    subdir: ${hydra.job.num}_${hydra.runtime.choices.lever}_s${seed}
  sweeper:
    params:
      lever: none,lr_3e-4,cosine,ema,curriculum,stride8,stride8_decoder,jitter_mild,queries_1000,synth_geometric,synth_textures,synth_large,synth_mix,synth_exposure,input_instance
