# SuperPoint protocol: at most 1000 keypoints, mutual NN, RANSAC (OpenCV's default 3 px), corner error.
name: homography
epsilons: [1, 3, 5]
max_keypoints: 1000
ransac: opencv
ransac_threshold_px: 3.0
