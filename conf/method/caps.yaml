# CAPS descriptors at SIFT keypoints (the paper's 'CAPS w/ SIFT kp.'); needs ckpt=PATH
name: caps
detector: sift
max_keypoints: 2048
superpoint_weights: null  # detector=superpoint ('SuperPoint + CAPS'): a local SuperPoint state-dict file
levels: [coarse, fine]  # descriptor levels: the paper's coarse || fine; [coarse] or [fine] to see each alone
coarse_weight: null  # the coarse level's weight in coarse || fine; null: the checkpoint's (1: the paper's)
