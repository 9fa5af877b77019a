# Camera-pose supervision (the paper): epipolar loss + 0.1 x cycle consistency, 1/sigma re-weighting, both levels.
name: pose
w_epipolar: 1.0
w_cycle: 0.1
w_gt: 0.0
w_triplet: 0.0
reweight: true
