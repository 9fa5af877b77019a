# "Ours supervised" (Sec. 3.4/4.3): L2 between predicted and ground-truth correspondence locations.
name: gt_l2
w_epipolar: 0.0
w_cycle: 0.0
w_gt: 1.0
w_triplet: 0.0
reweight: true
