# CAPS descriptors at SIFT keypoints (the paper's 'CAPS w/ SIFT kp.'); needs ckpt=PATH
name: caps
detector: sift
max_keypoints: 2048
superpoint_weights: null  # detector=superpoint ('SuperPoint + CAPS'): a local SuperPoint state-dict file
levels: [coarse, fine]  # descriptor levels: the paper's coarse || fine; [coarse] or [fine] to see each alone
coarse_weight: null  # the coarse level's weight in coarse || fine; null: the checkpoint's (1: the paper's)
scales: null  # the descriptor pyramid's input scales, e.g. [1,1.5,2]; null: the checkpoint's (1: the paper's one pass)
# test-time frame search (capslight.features.frames, not the paper's): each image also described at every
# rotation x scale, a pair matched at the frames with the most distinctive matches (ratio < 0.8); the grid
# measured in docs/results/frame-search.md:
# frame_rotations_deg=[0,45,-45,90,-90] frame_scales=[1,1.41,2,0.71,0.5]
frame_rotations_deg: null
frame_scales: null
# keypoint-frame steering (capslight.features.steering, not the paper's): each keypoint described in the image
# turned by its SIFT orientation (steer_rotation_bins bins) and resized toward steer_canonical_size px by
# steer_scales, the frames around each keypoint blended; one descriptor per keypoint, exportable. `make eval-real
# STEER=1` sets steer_rotation_bins=8 steer_scales=[2,1.41,1,0.71,0.5,0.35,0.25] steer_canonical_size=5.2
# steer_keep_upright=true
steer_rotation_bins: null
steer_scales: null
steer_canonical_size: 8.0
# the upright descriptor (turn 0, the same scale blend) beside the steered one, twice the width per keypoint:
# keeps the "up" of gravity-aligned photos at no extra forward pass; needs steer_rotation_bins > 1
steer_keep_upright: false
