# @package _global_
# What `make train` runs: the embedded dataset on a 2-core CPU, sized for at most 20 min in all on a fresh clone
# (docs/results/make-train.md). The schema's defaults (which carry the fidelity sweep's four winning switches) plus
# the training levers that won (docs/results/levers.md): coarse features at stride 8
# (conf/research/lever/stride8.yaml), an EMA of the weights (conf/research/lever/ema.yaml: it pays from ~1500 steps
# on) and an instance-normalised input, at batch 2 and 192x256; a one-block layer3 and progressive resizing, the
# levers that buy steps in fp32 (docs/results/fp32.md). `make train-long` (experiment=train_long) is this
# recipe, longer, on the paper's input.
experiment_name: cpu_default
model:
  coarse_stride: 8
  # The test-time descriptor leans on the fine level: [0.75 coarse, fine] / 1.25 instead of the paper's equal
  # halves (chosen on the val split over four checkpoints of this recipe; docs/results/coarse-weight.md).
  # Training does not read it; the evaluation adds the paper's descriptor as the row caps[w=1].
  descriptor_coarse_weight: 0.75
  # The test-time descriptor pyramid (CAPSNet.fuse_scales): each test image described at 1 and 2 times the size it
  # is given at, each level's descriptors summed and re-normalised. On the val split (MMA@3 + pose AUC@10, three
  # checkpoints of this recipe's length, seven sets of the scales 1, 1.25, 1.5 and 2) it ties with [1, 1.25, 1.5,
  # 2] at 5 instead of 8.8 one-pass costs, which keeps the evaluation inside make train's 20 minutes
  # (docs/results/fp32.md). Training and the learning curve do not read it; the evaluation adds the one pass as
  # the row caps[1x] (a view of scale 1, no extra pass).
  descriptor_scales: [1.0, 2.0]
  # Each image's channels standardised over its own pixels before the backbone
  # (conf/research/lever/input_instance.yaml), where the paper feeds the ImageNet-normalised image: invariant to a
  # global exposure change, and it learnt faster from step 0 on the embedded data (docs/results/train-long.md).
  input_norm: instance
  backbone:
    # layer3 cut to its first block (conf/research/lever/layer3_one.yaml): at stride 8 the dilated layer3 is the
    # costliest stage, and one block buys more steps in make train's budget. With progressive resizing (below) and
    # the descriptor pyramid it put both seeds above SIFT on both criteria at equal time (docs/results/fp32.md).
    layer3_blocks: 1
  matching:
    # The softmax temperature of both levels' matching distributions (the schema's 0.1): 0.05 learnt faster at
    # make train's length, two seeds at 1000 equal steps, mostly through the coarse level, and at train-long's
    # 4400 against 0.1 on the same machine (docs/results/temperature.md); 0.2 was worse. Test-time matching
    # (mutual NN on unit descriptors) does not read it.
    temperature: 0.05
optim:
  # Twice the paper's Adam lr (1e-4): in fp32 the budget stops at 1300-1700 steps. Chosen on the 300-pair tuning draw
  # (MMA@3 + pose AUC@10) against 1e-4 and 3e-4, then on the 1000-pair draw above the 1e-4 checkpoint of 1664 steps
  # on MMA@1 and MMA@3 in 1449 (docs/results/fp32.md#a-higher-learning-rate).
  lr: 2.0e-4
  ema_decay: 0.99
data:
  # 2 pairs a step, twice the steps: more updates for the same images, which won at equal wall-clock time on the
  # AVX2 machine (docs/results/per-second.md, docs/results/levers.md)
  batch_size: 2
  # Training (and validation) images at 192x256: a step costs 2/3 of a 240x320 one, and the extra steps won at equal
  # wall-clock time (docs/results/per-second.md); the network is fully convolutional, and the test split and the
  # learning curve are scored at their stored 240x320
  image_size: [192, 256]
curriculum:
  # Progressive resizing (conf/research/lever/progressive.yaml): the first 63% of the steps, or of the time budget
  # when it binds first, on 144x192 images (cheaper steps), data.image_size from then on (docs/results/fp32.md)
  image_size_start: [144, 192]
  image_size_switch_step: 1512
evaluation:
  # The final weights, not the best validation's. The budget fixes the run's length, and with progressive resizing
  # the validations before the switch score a network trained at another size: in a fresh run the monitor
  # (val/epipolar_px, 0.5% apart) chose step 1200, 26 steps after the switch, over the final step 1581, which the
  # val split's MMA@3 + AUC@10 ties with it (docs/results/fp32.md). make train-long does the same.
  checkpoint: last
trainer:
  max_steps: 2400
  val_check_interval: 400
  # The 20-minute bound of `make train` on any 2-core CPU, set-up, data and evaluation included (their measured
  # share: docs/results/make-train.md). A CPU that cannot reach max_steps in it stops at the step it reaches,
  # is evaluated, and says so. trainer.max_time=null runs every step. 14.5 min since the evaluation describes each
  # test image once (about a minute less of it, docs/results/fp32.md#the-evaluation-describes-each-image-once).
  max_time: "00:00:14:30"
