# @package _global_
# `make train-long` (issue 10): `make train`'s recipe (experiment=cpu_default: the CPU default with issue 9's four
# winning switches, stride-8 coarse features, an EMA of the weights, the instance-normalised input, batch 2 at
# 192x256, the test-time coarse weight 0.75) for 4400 steps within the issue's 75 min of training. 4400: where the longest measured run of this recipe
# had its best validation epipolar error, with the validation MMA@3 flat around it (README "Toward SIFT", "make
# train's recipe, longer"; experiments/long_b2/). A CPU that cannot reach 4400 steps in 75 min stops at the step it
# reaches, is evaluated, and says so (the README has the steps measured per machine). The batch-4 recipe at 240x320
# this replaced is in the same README section.
defaults:
  - cpu_default
  - _self_
experiment_name: train_long
trainer:
  max_steps: 4400
  val_check_interval: 400
  max_time: "00:01:15:00"  # the issue's 75 min of training
evaluation:
  curve_every_n_steps: 400  # with each validation, as in the measured runs
