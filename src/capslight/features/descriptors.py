"""Classical descriptors at given keypoints, the baselines: SIFT, RootSIFT, ORB (and dense SIFT on a grid).

Any of them can describe any detector's keypoints (``(N, 2)`` pixel coordinates, ``capslight.geometry``'s
convention, one row per input point, in order): points that coincide with a SIFT detection of the image reuse its
scale and orientation (so SIFT at SIFT keypoints is the true SIFT descriptor), other points get an upright patch
of a default size.
"""

from __future__ import annotations

import hashlib

import cv2
import numpy as np
import torch

from capslight.image import to_gray
from capslight.keypoints.sift import SiftDetector

__all__ = ["sift_describe", "orb_describe", "rootsift", "SIFT_DEFAULT_SIZE"]

SIFT_DEFAULT_SIZE = 12.0  # keypoint diameter used to describe points that carry no scale (grid / foreign detectors)


def rootsift(desc: np.ndarray, eps: float = 1e-7) -> np.ndarray:
    """RootSIFT (Arandjelovic & Zisserman 2012): L1-normalise, square root; the result has unit L2 norm."""
    desc = desc.astype(np.float32)
    desc = desc / (np.abs(desc).sum(axis=1, keepdims=True) + eps)
    return np.sqrt(desc)


class _CvKeypointLookup:
    """Remembers the OpenCV SIFT keypoints detected in recent images, so that describing the *same* points given
    only as ``(N, 2)`` reuses their scale and orientation (the true SIFT descriptor), while other points get a
    default size and upright orientation."""

    def __init__(self, capacity: int = 8):
        self.capacity = capacity
        self._store: dict[str, list[cv2.KeyPoint]] = {}

    @staticmethod
    def key(image: np.ndarray) -> str:
        return hashlib.blake2b(np.ascontiguousarray(image).data, digest_size=16).hexdigest() + str(image.shape)

    def get(self, image: np.ndarray) -> list[cv2.KeyPoint]:
        k = self.key(image)
        if k not in self._store:
            if len(self._store) >= self.capacity:
                self._store.pop(next(iter(self._store)))
            self._store[k] = SiftDetector(None, unique=True).cv_keypoints(image)
        return self._store[k]


_SIFT_LOOKUP = _CvKeypointLookup()


def _keypoints_for(image: np.ndarray, xy: np.ndarray, default_size: float, reuse_detected: bool):
    kps = [cv2.KeyPoint(float(x), float(y), default_size, 0.0) for x, y in xy]
    if reuse_detected and len(xy):
        det = _SIFT_LOOKUP.get(image)
        if det:
            dxy = np.array([k.pt for k in det], np.float32)
            # nearest detected keypoint within 0.5 px: the point *is* that SIFT keypoint
            d = torch.cdist(torch.from_numpy(xy), torch.from_numpy(dxy))
            dmin, arg = d.min(dim=1)
            for i in (dmin <= 0.5).nonzero().squeeze(1).tolist():
                src = det[int(arg[i])]
                kps[i] = cv2.KeyPoint(float(xy[i, 0]), float(xy[i, 1]), src.size, src.angle, src.response, src.octave)
    return kps


def sift_describe(
    image: np.ndarray,
    xy: np.ndarray,
    *,
    root: bool = False,
    default_size: float = SIFT_DEFAULT_SIZE,
    reuse_detected: bool = True,
    cv_keypoints: list[cv2.KeyPoint] | None = None,
) -> np.ndarray:
    """SIFT (or RootSIFT) descriptors ``(N, 128)`` float32 at ``xy (N, 2)``, one row per input point, in order.

    Points that coincide with a SIFT detection of this image use its scale and orientation; others (grid points,
    other detectors) a ``default_size`` upright patch. ``cv_keypoints`` overrides both.
    """
    xy = np.asarray(xy, np.float32).reshape(-1, 2)
    if len(xy) == 0:
        return np.zeros((0, 128), np.float32)
    kps = cv_keypoints if cv_keypoints is not None else _keypoints_for(image, xy, default_size, reuse_detected)
    gray = to_gray(image)
    sift = cv2.SIFT_create()
    out_kps, desc = sift.compute(gray, kps)
    if desc is None or len(out_kps) != len(kps):
        raise ValueError(f"OpenCV SIFT dropped keypoints: {len(kps)} in, {0 if desc is None else len(out_kps)} out")
    desc = desc.astype(np.float32)
    if root:
        return rootsift(desc)
    return desc / (np.linalg.norm(desc, axis=1, keepdims=True) + 1e-7)


def orb_describe(image: np.ndarray, xy: np.ndarray, size: float = 31.0) -> np.ndarray:
    """ORB descriptors ``(N, 32)`` uint8 (packed bits) at ``xy (N, 2)``, one row per point.

    OpenCV drops keypoints too close to the border; padding the image by the patch size keeps every point."""
    xy = np.asarray(xy, np.float32).reshape(-1, 2)
    if len(xy) == 0:
        return np.zeros((0, 32), np.uint8)
    pad = int(np.ceil(size)) + 2
    gray = cv2.copyMakeBorder(to_gray(image), pad, pad, pad, pad, cv2.BORDER_REFLECT_101)
    orb = cv2.ORB_create(edgeThreshold=pad - 1, patchSize=int(size))
    # Upright (angle 0): a location alone carries no orientation; ORB's own keypoints are described by OrbMethod.
    kps = [cv2.KeyPoint(float(x) + pad, float(y) + pad, size, 0.0, 0.0, 0, i) for i, (x, y) in enumerate(xy)]
    out_kps, desc = orb.compute(gray, kps)
    if desc is None or len(out_kps) != len(kps):
        raise ValueError(f"OpenCV ORB dropped keypoints: {len(kps)} in, {0 if desc is None else len(out_kps)} out")
    order = np.argsort([k.class_id for k in out_kps])
    return desc[order]
