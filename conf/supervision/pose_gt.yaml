# Pose losses plus the GT-L2 term where ground truth exists (the combination the paper leaves to future work).
name: pose_gt
terms:
  epipolar: 1.0
  cycle: 0.1
  gt_l2: 1.0
reweight: true
