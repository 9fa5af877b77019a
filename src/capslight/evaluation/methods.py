"""Feature methods: one interface for CAPS and the SIFT / RootSIFT / ORB baselines, so every benchmark runs every
method through the same code path.

A method has
  * ``extract(image) -> {"keypoints": (N, 2) f32, "descriptors": (N, D), "scores": (N,) f32}``,
  * ``describe(image, keypoints (N, 2)) -> (N, D)`` (a *describer*: descriptors at given points, in order),
  * ``dense(image, stride) -> (xy (M, 2), descriptors (M, D))`` for the dense PCK protocol,
  * ``binary`` (Hamming matching) and ``config()`` (a JSON-able dict; with ``fingerprint()`` it keys the cache).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from capslight.evaluation.keypoints import (
    detect_cv,
    detect_keypoints,
    grid_points,
    orb_describe,
    rootsift,
    sift_describe,
    to_gray,
)
from capslight.models.caps_net import DESCRIPTOR_LEVELS, descriptor_levels

__all__ = ["FeatureMethod", "SiftMethod", "OrbMethod", "CapsMethod", "build_method", "file_fingerprint"]


class FeatureMethod(Protocol):
    name: str
    binary: bool

    def extract(self, image: np.ndarray) -> dict[str, np.ndarray]: ...

    def describe(self, image: np.ndarray, keypoints: np.ndarray) -> np.ndarray: ...

    def dense(self, image: np.ndarray, stride: int) -> tuple[np.ndarray, np.ndarray]: ...

    def config(self) -> dict[str, Any]: ...


def file_fingerprint(path: str | Path | None) -> str | None:
    """Identity of a checkpoint for cache keys: path, size and mtime (hashing a large file each run is slow)."""
    if path is None:
        return None
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"checkpoint file not found: {p}")
    st = p.stat()
    return f"{p.resolve()}:{st.st_size}:{st.st_mtime_ns}"


def fingerprint(cfg: dict[str, Any]) -> str:
    return hashlib.sha1(json.dumps(cfg, sort_keys=True, default=str).encode()).hexdigest()[:16]


@dataclass
class SiftMethod:
    """OpenCV SIFT keypoints + SIFT (``root=False``) or RootSIFT descriptors (unit L2 norm either way)."""

    max_keypoints: int | None = 2048
    root: bool = False
    detector: str = "sift"
    dense_size: float = 12.0
    name: str = field(default="")
    binary: bool = False
    superpoint_weights: str | None = None  # weights file of detector "superpoint"

    def __post_init__(self):
        self.name = self.name or ("rootsift" if self.root else "sift")

    def extract(self, image: np.ndarray) -> dict[str, np.ndarray]:
        import cv2

        if self.detector == "sift":
            kps = detect_cv(image, "sift", self.max_keypoints)
            if not kps:
                return _empty(image, 128, np.float32)
            kps, desc = cv2.SIFT_create().compute(to_gray(image), kps)
            desc = desc.astype(np.float32)
            desc = rootsift(desc) if self.root else desc / (np.linalg.norm(desc, axis=1, keepdims=True) + 1e-7)
            xy = np.array([k.pt for k in kps], np.float32)
            return _feats(image, xy, desc, np.array([k.response for k in kps], np.float32))
        xy, scores = detect_keypoints(image, self.detector, self.max_keypoints, weights=self.superpoint_weights)
        return _feats(image, xy, self.describe(image, xy), scores)

    def describe(self, image: np.ndarray, keypoints: np.ndarray) -> np.ndarray:
        return sift_describe(image, keypoints, root=self.root)

    def dense(self, image: np.ndarray, stride: int) -> tuple[np.ndarray, np.ndarray]:
        # Dense SIFT (the paper's PCK baseline): fixed-size upright descriptors on a regular grid.
        xy = grid_points(image.shape[:2], stride)
        return xy, sift_describe(image, xy, root=self.root, default_size=self.dense_size, reuse_detected=False)

    def config(self) -> dict[str, Any]:
        return {"name": self.name, "max_keypoints": self.max_keypoints, "root": self.root,
                "detector": self.detector, "dense_size": self.dense_size, **_sp_config(self.detector,
                                                                                         self.superpoint_weights)}


@dataclass
class OrbMethod:
    """OpenCV ORB keypoints and binary descriptors (Hamming matching)."""

    max_keypoints: int | None = 2048
    name: str = "orb"
    binary: bool = True

    def extract(self, image: np.ndarray) -> dict[str, np.ndarray]:
        import cv2

        kps = detect_cv(image, "orb", self.max_keypoints)
        if not kps:
            return _empty(image, 32, np.uint8)
        kps, desc = cv2.ORB_create().compute(to_gray(image), kps)
        if desc is None:
            return _empty(image, 32, np.uint8)
        xy = np.array([k.pt for k in kps], np.float32)
        return _feats(image, xy, desc, np.array([k.response for k in kps], np.float32))

    def describe(self, image: np.ndarray, keypoints: np.ndarray) -> np.ndarray:
        return orb_describe(image, keypoints)

    def dense(self, image: np.ndarray, stride: int) -> tuple[np.ndarray, np.ndarray]:
        xy = grid_points(image.shape[:2], stride)
        return xy, orb_describe(image, xy)

    def config(self) -> dict[str, Any]:
        return {"name": self.name, "max_keypoints": self.max_keypoints}


class CapsMethod:
    """CAPS descriptors (:class:`capslight.evaluation.api.CAPS`) at the keypoints of a classical detector."""

    binary = False

    def __init__(self, caps, detector: str = "sift", max_keypoints: int | None = 2048, name: str = "caps",
                 ckpt: str | None = None, superpoint_weights: str | None = None,
                 levels: tuple[str, ...] | list[str] | None = None):
        self.caps = caps
        self.levels = descriptor_levels(levels)  # None: coarse + fine (the paper's)
        self.detector = detector
        self.superpoint_weights = superpoint_weights
        self.max_keypoints = max_keypoints
        self.name = name
        self.ckpt = ckpt

    def extract(self, image: np.ndarray) -> dict[str, np.ndarray]:
        xy, scores = detect_keypoints(image, self.detector, self.max_keypoints, weights=self.superpoint_weights)
        return _feats(image, xy, self.describe(image, xy), scores)

    def describe(self, image: np.ndarray, keypoints: np.ndarray) -> np.ndarray:
        out = self.caps.extract(image, keypoints=np.asarray(keypoints, np.float32), levels=self.levels)
        return out["descriptors"]

    def dense(self, image: np.ndarray, stride: int) -> tuple[np.ndarray, np.ndarray]:
        xy = grid_points(image.shape[:2], stride)
        return xy, self.describe(image, xy)

    def config(self) -> dict[str, Any]:
        return {"name": self.name, "detector": self.detector, "max_keypoints": self.max_keypoints,
                "ckpt": file_fingerprint(self.ckpt) if self.ckpt else None,
                # only a non-default choice enters the cache key, so caches of the paper's descriptor stay valid
                **({"levels": list(self.levels)} if self.levels != DESCRIPTOR_LEVELS else {}),
                **_sp_config(self.detector, self.superpoint_weights)}


def _sp_config(detector: str, weights: str | None) -> dict[str, Any]:
    # Only SuperPoint keypoints depend on the weights file: other detectors keep their cache keys unchanged.
    if detector != "superpoint":
        return {}
    # a missing file is reported by the detector itself, with the SuperPoint wording
    return {"superpoint_weights": file_fingerprint(weights) if weights and Path(weights).is_file() else weights}


def _feats(image: np.ndarray, xy: np.ndarray, desc: np.ndarray, scores: np.ndarray) -> dict[str, np.ndarray]:
    """The features dict every method returns; ``image_hw`` (2,) int64 is the size of the described image."""
    return {"keypoints": np.asarray(xy, np.float32).reshape(-1, 2), "descriptors": desc,
            "scores": np.asarray(scores, np.float32), "image_hw": np.array(image.shape[:2], np.int64)}


def _empty(image: np.ndarray, dim: int, dtype) -> dict[str, np.ndarray]:
    return _feats(image, np.zeros((0, 2), np.float32), np.zeros((0, dim), dtype), np.zeros(0, np.float32))


def build_method(name: str, *, max_keypoints: int | None = 2048, detector: str = "sift", ckpt: str | None = None,
                 device: str = "cpu", caps=None, superpoint_weights: str | None = None,
                 levels: tuple[str, ...] | list[str] | None = None) -> FeatureMethod:
    """Build a method by name: ``sift``, ``rootsift``, ``orb`` or ``caps`` (needs ``ckpt`` or a ``caps`` object).
    ``superpoint_weights``: the local weights file of ``detector="superpoint"``; ``levels``: CAPS descriptor levels
    (``None``: coarse and fine)."""
    sp = superpoint_weights
    if name == "sift":
        return SiftMethod(max_keypoints=max_keypoints, detector=detector, superpoint_weights=sp)
    if name == "rootsift":
        return SiftMethod(max_keypoints=max_keypoints, root=True, detector=detector, superpoint_weights=sp)
    if name == "orb":
        return OrbMethod(max_keypoints=max_keypoints)
    if name == "caps":
        if caps is None:
            if ckpt is None:
                raise ValueError("method 'caps' needs ckpt=<path to a capslight checkpoint>")
            from capslight.evaluation.api import CAPS

            caps = CAPS.from_checkpoint(ckpt, device=device)
        return CapsMethod(caps, detector=detector, max_keypoints=max_keypoints, ckpt=ckpt, superpoint_weights=sp,
                          levels=levels)
    raise ValueError(f"method {name!r} is not one of sift|rootsift|orb|caps")
