# DISK (Tyszkiewicz et al. 2020), `depth` weights from the peers extra: its own keypoints and descriptors.
# detector=<other>: DISK descriptors at that detector's keypoints; `detector: disk` in another method (e.g.
# method=caps method.detector=disk): that method's descriptors at DISK keypoints.
name: disk
detector: disk
max_keypoints: 2048
