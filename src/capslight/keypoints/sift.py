"""One configurable OpenCV SIFT detector for training queries and evaluation keypoints.

OpenCV's keypoint coordinates put pixel centres on integers, which is ``capslight.geometry``'s convention, so
they are used as they come. Two set-ups are in use, both from :class:`SiftDetector`'s parameters:

* training queries (the paper samples 90% of its queries at SIFT keypoints; :func:`detect_sift`, stored in the
  shards): ``unique=True`` (SIFT reports one keypoint per dominant orientation, a query is a location) and
  ``opencv_budget=1.3`` (OpenCV itself keeps the strongest ``int(1.3 max_keypoints) + 8``, leaving room for the
  removed duplicates);
* evaluation keypoints (the SIFT baselines and "CAPS w/ SIFT kp."): every keypoint with its orientation
  (``unique=False``, ``opencv_budget=None``); the shards comparison uses ``unique=True`` since every method
  describes locations.

Either way the keypoints are sorted by response, strongest first (a stable sort, so ties keep OpenCV's order),
and cut at ``max_keypoints`` ourselves (OpenCV's own cap keeps ties, so it is not exact).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from capslight.image import to_gray

__all__ = ["SiftDetector", "detect_sift", "unique_locations", "TRAINING_SIFT"]


def unique_locations(kps: list[cv2.KeyPoint]) -> list[cv2.KeyPoint]:
    """Keep the first (strongest, for a response-sorted list) of keypoints sharing a location (to 0.01 px)."""
    if not kps:
        return []
    xy = np.array([k.pt for k in kps], np.float32)
    _, first = np.unique(np.round(xy, 2), axis=0, return_index=True)
    return [kps[i] for i in np.sort(first)]


@dataclass(frozen=True)
class SiftDetector:
    """OpenCV SIFT keypoints of a uint8 RGB or grey image, strongest first.

    Args:
        max_keypoints: at most this many (``None``: all).
        unique: one keypoint per location (the strongest), see :func:`unique_locations`.
        opencv_budget: pass ``nfeatures = int(max_keypoints * opencv_budget) + 8`` to OpenCV (``None``: 0, all).
        contrast_threshold: OpenCV's ``contrastThreshold``.
    """

    max_keypoints: int | None = 2048
    unique: bool = False
    opencv_budget: float | None = None
    contrast_threshold: float = 0.04

    def cv_keypoints(self, image: np.ndarray) -> list[cv2.KeyPoint]:
        """The ``cv2.KeyPoint`` list (with scale and orientation)."""
        n = self.max_keypoints
        if n is not None and n <= 0:
            return []
        gray = to_gray(image)
        nfeatures = 0 if self.opencv_budget is None or n is None else int(n * self.opencv_budget) + 8
        kps = list(cv2.SIFT_create(nfeatures=nfeatures, contrastThreshold=self.contrast_threshold).detect(gray, None))
        kps.sort(key=lambda k: -k.response)
        if self.unique:
            kps = unique_locations(kps)
        return kps[:n] if n is not None else kps

    def detect(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(N, 2)`` float32 pixel coordinates and ``(N,)`` float32 responses."""
        kps = self.cv_keypoints(image)
        xy = np.array([k.pt for k in kps], np.float32).reshape(-1, 2)
        return np.ascontiguousarray(xy), np.array([k.response for k in kps], np.float32)


TRAINING_SIFT = SiftDetector(max_keypoints=1024, unique=True, opencv_budget=1.3)


def detect_sift(image: np.ndarray, max_keypoints: int = 1024) -> np.ndarray:
    """Training query candidates: ``(M, 2)`` float32 unique SIFT locations, ``M <= max_keypoints``, strongest
    first (:data:`TRAINING_SIFT` with this budget)."""
    return SiftDetector(max_keypoints, unique=True, opencv_budget=1.3).detect(image)[0]
