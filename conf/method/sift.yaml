name: sift
detector: sift
max_keypoints: 2048
