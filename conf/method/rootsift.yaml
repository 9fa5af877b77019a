name: rootsift
detector: sift
max_keypoints: 2048
