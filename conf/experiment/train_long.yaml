# @package _global_
# `make train-long`: `make train`'s recipe (experiment=cpu_default: the CPU default with the fidelity sweep's four
# winning switches, stride-8 coarse features, an EMA of the weights, batch 2 at 192x256, the test-time coarse
# weight 0.75, softmax temperature 0.05) for 4400 steps, the paper's input and then the instance-normalised one,
# within a 75-min training budget. 4400: where the longest measured run of this recipe had its best
# validation epipolar error, with the validation MMA@3 flat around it (docs/results/train-long.md,
# docs/results/levers.md; experiments/long_b2/). A CPU that cannot reach 4400 steps in 75 min stops at the step it
# reaches, is evaluated, and says so (docs/results/train-long.md has the steps measured per machine, and the
# batch-4 recipe at 240x320 under "The batch-4 long runs").
defaults:
  - cpu_default
  - _self_
experiment_name: train_long
model:
  # The paper's ImageNet-normalised input for the first 3600 steps, make train's instance-normalised one for the last
  # 800 (a curriculum switch: curriculum.input_norm_to). From step 0 to 3600 (two seeds) the instance input lost 5-6
  # pose AUC@10 on fountain and the SfM smoke test for +2 on HPatches, where at make train's ~1000 steps it gains +6
  # MMA@3; its last 800 steps on top of the paper's 3600 won on every set but the SfM smoke test
  # (docs/results/train-long.md). A CPU the 75 min budget stops early switches at the same share of the budget.
  input_norm: imagenet
  # The one-pass descriptor, not make train's pyramid: this recipe's checkpoint is what ships for real photos, where
  # the pyramid has not been measured (it was chosen on the synth val split; docs/results/fp32.md).
  descriptor_scales: [1.0]
  # make train's speed levers are not this recipe's: its checkpoint (the whole layer3, at 192x256 throughout) is the
  # one that ships
  backbone:
    layer3_blocks: null
optim:
  # the paper's lr, not make train's 2e-4: this recipe's 4400 steps were measured at 1e-4, and its checkpoint ships
  lr: 1.0e-4
curriculum:
  input_norm_to: instance
  input_norm_switch_step: 3600
  image_size_start: null
trainer:
  max_steps: 4400
  val_check_interval: 400
  max_time: "00:01:15:00"  # the 75-min training budget
evaluation:
  curve_every_n_steps: 400  # with each validation, as in the measured runs
  # the final weights, not the best validation's: the recipe's length is measured, its last steps are the switched
  # input, and the validation split does not rank long checkpoints as the test and real sets do
  # (docs/results/train-long.md)
  checkpoint: last
