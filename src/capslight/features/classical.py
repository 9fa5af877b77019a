"""The classical baselines as feature methods: SIFT, RootSIFT (OpenCV SIFT keypoints, unit-L2 descriptors) and
ORB (binary, Hamming matching). At their own detector's keypoints they use OpenCV's keypoints with scale and
orientation; at any other detector's keypoints the descriptors of :mod:`capslight.features.descriptors`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from capslight.features.descriptors import orb_describe, rootsift, sift_describe
from capslight.features.methods import FeatureMethod, MethodConfig, register_method
from capslight.image import to_gray
from capslight.keypoints import cv_keypoint_arrays, detect_cv

__all__ = ["SiftConfig", "SiftMethod", "RootSiftMethod", "OrbConfig", "OrbMethod"]


def _own_keypoints(image: np.ndarray, detector: str, max_keypoints: int | None, extractor, dim: int, dtype):
    """OpenCV's keypoints of ``detector`` described by ``extractor`` (their own scale and orientation): ``(N, 2)``
    xy, ``(N, dim)`` descriptors, ``(N,)`` responses and the keypoint attributes ``{"scales": (N,), "oris": (N,)}``
    hloc writes (:func:`~capslight.keypoints.cv_keypoint_arrays`); empty arrays when nothing is detected or kept."""
    kps = detect_cv(image, detector, max_keypoints)
    desc = None
    if kps:
        kps, desc = extractor.compute(to_gray(image), kps)
    if not kps or desc is None:
        return (np.zeros((0, 2), np.float32), np.zeros((0, dim), dtype), np.zeros(0, np.float32),
                {"scales": np.zeros(0, np.float32), "oris": np.zeros(0, np.float32)})
    xy, responses, attrs = cv_keypoint_arrays(kps)
    return xy, desc, responses, attrs


@dataclass
class SiftConfig(MethodConfig):
    root: bool = False  # RootSIFT
    dense_size: float = 12.0  # keypoint diameter of dense SIFT (the paper's PCK baseline)


@register_method("sift")
class SiftMethod(FeatureMethod):
    """OpenCV SIFT keypoints + SIFT (``root=False``) or RootSIFT descriptors (unit L2 norm either way)."""

    Config = SiftConfig

    def __init__(self, cfg: SiftConfig | None = None, **options):
        super().__init__(cfg, **options)
        self.name = "rootsift" if self.cfg.root else "sift"

    def _extract(self, image):
        if self.cfg.detector != "sift":
            return super()._extract(image)
        xy, desc, scores, attrs = _own_keypoints(image, "sift", self.cfg.max_keypoints, cv2.SIFT_create(), 128,
                                                 np.float32)
        desc = desc.astype(np.float32)
        desc = rootsift(desc) if self.cfg.root else desc / (np.linalg.norm(desc, axis=1, keepdims=True) + 1e-7)
        return xy, desc, scores, attrs

    def _describe(self, image, xy):
        return sift_describe(image, xy, root=self.cfg.root)

    def _dense(self, image, xy):
        # Dense SIFT (the paper's PCK baseline): fixed-size upright descriptors on a regular grid.
        return sift_describe(image, xy, root=self.cfg.root, default_size=self.cfg.dense_size, reuse_detected=False)

    def _config(self) -> dict[str, Any]:
        return {"root": self.cfg.root, "dense_size": self.cfg.dense_size, **super()._config()}


@register_method("rootsift")
class RootSiftMethod(SiftMethod):
    """:class:`SiftMethod` with ``root=True``."""

    def __init__(self, cfg: SiftConfig | None = None, **options):
        super().__init__(cfg, **options)
        self.cfg.root = True
        self.name = "rootsift"


@dataclass
class OrbConfig(MethodConfig):
    detector: str = "orb"


@register_method("orb")
class OrbMethod(FeatureMethod):
    """OpenCV ORB keypoints and binary descriptors (Hamming matching)."""

    Config = OrbConfig
    binary = True

    def _extract(self, image):
        if self.cfg.detector != "orb":
            return super()._extract(image)
        return _own_keypoints(image, "orb", self.cfg.max_keypoints, cv2.ORB_create(), 32, np.uint8)

    def _describe(self, image, xy):
        return orb_describe(image, xy)

    def _config(self) -> dict[str, Any]:
        # ORB at its own keypoints keeps the cache key it always had (name and budget only)
        return {} if self.cfg.detector == "orb" else super()._config()
