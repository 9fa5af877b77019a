# capslight shards with depth: SIFT keypoints, every method describes the same points; MMA @1/3/5 px + pose.
name: shards
thresholds: [1, 3, 5]
num_keypoints: 1024
