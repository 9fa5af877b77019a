"""Keypoint detectors, one stack for training queries and evaluation: SIFT (:mod:`.sift`), ORB / Harris / GFTT /
Hessian / DoG / grid (:mod:`.detectors`) and SuperPoint from a local weights file (:mod:`.superpoint`)."""

from capslight.keypoints.detectors import DETECTORS, cv_keypoint_arrays, detect_cv, detect_keypoints, grid_points
from capslight.keypoints.sift import TRAINING_SIFT, SiftDetector, detect_sift, unique_locations

__all__ = ["DETECTORS", "detect_keypoints", "detect_cv", "cv_keypoint_arrays", "grid_points", "SiftDetector",
           "detect_sift", "unique_locations", "TRAINING_SIFT"]
