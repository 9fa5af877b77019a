"""SIFT query candidates (the paper samples 90% of its training queries at SIFT keypoints)."""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["detect_sift"]


def detect_sift(image: np.ndarray, max_keypoints: int = 1024) -> np.ndarray:
    """OpenCV SIFT keypoint locations of an RGB or grey uint8 image, strongest first.

    OpenCV's keypoint coordinates put pixel centres on integers, which is ``capslight.geometry``'s convention, so
    they are stored as they come.

    Returns:
        float32 ``(M, 2)`` pixel coordinates, ``M <= max_keypoints``, unique locations (SIFT reports one point
        per dominant orientation, so the same location can appear several times).
    """
    if max_keypoints <= 0:
        return np.zeros((0, 2), np.float32)
    if image.dtype != np.uint8:
        raise ValueError(f"image must be uint8; got {image.dtype}")
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
    # Ask for more than needed: duplicates (one per orientation) are removed below.
    sift = cv2.SIFT_create(nfeatures=int(max_keypoints * 1.3) + 8)
    kps = sift.detect(gray, None)
    if not kps:
        return np.zeros((0, 2), np.float32)
    kps = sorted(kps, key=lambda k: -k.response)
    xy = np.array([k.pt for k in kps], np.float32)
    _, first = np.unique(np.round(xy, 2), axis=0, return_index=True)
    xy = xy[np.sort(first)]
    return np.ascontiguousarray(xy[:max_keypoints])
