# @package _global_
# `make train-long` (issue 10): `make train`'s recipe (experiment=cpu_default: the CPU default with issue 9's four
# winning switches, stride-8 coarse features, an EMA of the weights, batch 2 at 192x256, the test-time coarse
# weight 0.75) for 4400 steps, on the paper's input, within the issue's 75 min of training. 4400: where the longest
# measured run of this recipe had its best validation epipolar error, with the validation MMA@3 flat around it
# (README "Toward SIFT", "make train's recipe, longer"; experiments/long_b2/). A CPU that cannot reach 4400 steps in
# 75 min stops at the step it reaches, is evaluated, and says so (the README has the steps measured per machine).
# The batch-4 recipe at 240x320 this replaced is in the same README section.
defaults:
  - cpu_default
  - _self_
experiment_name: train_long
model:
  # The paper's ImageNet-normalised input, not make train's instance-normalised one: from step 0 to 3600 steps (two
  # seeds) the instance input lost 5-6 pose AUC@10 on fountain and the SfM smoke test for +2 on HPatches, where at
  # make train's ~1000 steps it gains +6 MMA@3 (README "make train's recipe, longer")
  input_norm: imagenet
trainer:
  max_steps: 4400
  val_check_interval: 400
  max_time: "00:01:15:00"  # the issue's 75 min of training
evaluation:
  curve_every_n_steps: 400  # with each validation, as in the measured runs
