name: orb
detector: orb
max_keypoints: 2048
