# Pose losses plus the GT-L2 term where ground truth exists (the combination the paper leaves to future work).
name: pose_gt
w_epipolar: 1.0
w_cycle: 0.1
w_gt: 1.0
w_triplet: 0.0
reweight: true
