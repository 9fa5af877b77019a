# "Ours supervised" (Sec. 3.4/4.3): L2 between predicted and ground-truth correspondence locations.
name: gt_l2
terms:
  gt_l2: 1.0
reweight: true
