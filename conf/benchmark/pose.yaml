# Essential matrix by RANSAC from mutual NN; epipolar threshold 1 px (SuperGlue's); accuracy @5/10, AUC @5/10/20.
name: pose
ransac: opencv
ransac_threshold_px: 1.0
