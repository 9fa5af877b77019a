# ALIKED (Zhao et al. 2023), aliked-n16 weights from the peers extra: its own keypoints and descriptors, the
# max_keypoints strongest (the budget every method gets). detector=<other>: ALIKED descriptors at its keypoints.
name: aliked
detector: aliked
max_keypoints: 2048
