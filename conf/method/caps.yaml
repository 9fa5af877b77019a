# CAPS descriptors at SIFT keypoints (the paper's 'CAPS w/ SIFT kp.'); needs ckpt=PATH
name: caps
detector: sift
max_keypoints: 2048
