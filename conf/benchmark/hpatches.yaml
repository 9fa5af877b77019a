# D2-Net sparse protocol: all keypoints, mutual NN, no ratio test; MMA at 1..10 px.
name: hpatches
thresholds: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
