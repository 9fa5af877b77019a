"""Feature methods: ONE interface for CAPS, the classical baselines and learned peers, and a registry of them.

A method (the :class:`Method` protocol) has
  * ``extract(image) -> {"keypoints": (N, 2) f32, "descriptors": (N, D), "scores": (N,) f32, "image_hw": (2,)}``
    (plus ``scales`` / ``oris`` (N,) f32 for keypoints that have them: SIFT and ORB at their own keypoints),
  * ``describe(image, keypoints (N, 2)) -> (N, D)``: descriptors at given points, one row per point, in order,
  * ``dense(image, stride) -> (xy (M, 2), descriptors (M, D))`` for the dense PCK protocol,
  * ``name``, ``binary`` (Hamming matching) and ``config()`` (a JSON-able dict; it keys the prediction cache).

:class:`FeatureMethod` is the base the built-in methods share: its config (a dataclass, one per method) names a
``detector`` (any of :data:`capslight.keypoints.DETECTORS`), so every descriptor can be computed at every
detector's keypoints (detector x descriptor composition), and a preprocessing ``resize`` (the longer image side;
``None``: native size) applied before detection and description, with keypoints always returned in the
coordinates of the given image.

Adding a method is one file: a :class:`FeatureMethod` subclass with its ``Config`` dataclass, decorated with
``@register_method("name")``, whose module is listed in :data:`METHOD_MODULES`.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, ClassVar, Protocol

import numpy as np

from capslight.image import resize_longer_side, scale_points
from capslight.keypoints import DETECTORS, detect_keypoints, grid_points
from capslight.registry import Registry

__all__ = ["Method", "FeatureMethod", "MethodConfig", "register_method", "method_class", "method_names",
           "build_method", "fingerprint", "file_fingerprint", "METHOD_MODULES", "METHODS", "KEYPOINT_ATTRS"]

# Modules whose import registers methods (a new method file adds its module here).
METHOD_MODULES = ["capslight.features.classical", "capslight.features.caps_method", "capslight.features.learned"]
METHODS = Registry("method", METHOD_MODULES)
# Per-keypoint attributes a method may return beside its keypoints (hloc's features.h5 names: AdaLAM reads them)
KEYPOINT_ATTRS = ("scales", "oris")


class Method(Protocol):
    name: str
    binary: bool

    def extract(self, image: np.ndarray) -> dict[str, np.ndarray]: ...

    def describe(self, image: np.ndarray, keypoints: np.ndarray) -> np.ndarray: ...

    def dense(self, image: np.ndarray, stride: int) -> tuple[np.ndarray, np.ndarray]: ...

    def config(self) -> dict[str, Any]: ...


@dataclass
class MethodConfig:
    """What every method's config has."""

    max_keypoints: int | None = 2048
    detector: str = "sift"  # sift | orb | harris | gftt | hessian | dog | grid | superpoint
    superpoint_weights: str | None = None  # local SuperPoint state-dict file for detector=superpoint
    resize: int | None = None  # longer image side before detection/description (None: native)


def register_method(name: str):
    """Class decorator: ``@register_method("sift")`` makes ``build_method("sift", ...)`` build the class."""

    def deco(cls):
        cls.name = name
        return METHODS.add(name, cls)

    return deco


def method_names() -> tuple[str, ...]:
    return METHODS.names()


def method_class(name: str) -> type[FeatureMethod]:
    return METHODS.get(name)


def build_method(name: str, **options) -> FeatureMethod:
    """Build the registered method ``name``: ``options`` are fields of its ``Config`` dataclass, or objects its
    constructor takes (``caps=`` for ``caps``); an unknown option is a ``ValueError`` naming it."""
    cls = method_class(name)
    names = {f.name for f in fields(cls.Config)}
    cfg = cls.Config(**{k: v for k, v in options.items() if k in names})
    extra = {k: v for k, v in options.items() if k not in names}
    try:
        return cls(cfg, **extra)
    except TypeError as e:
        raise ValueError(f"method {name!r}: unknown option(s) {sorted(extra)} ({e}); its config fields are "
                         f"{sorted(names)}") from None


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


def features_dict(image: np.ndarray, xy: np.ndarray, desc: np.ndarray, scores: np.ndarray) -> dict[str, np.ndarray]:
    """The features dict every method returns; ``image_hw`` (2,) int64 is the size of the given image."""
    return {"keypoints": np.asarray(xy, np.float32).reshape(-1, 2), "descriptors": desc,
            "scores": np.asarray(scores, np.float32), "image_hw": np.array(image.shape[:2], np.int64)}


class FeatureMethod:
    """Base of the built-in methods: preprocessing resize and detector x descriptor composition.

    Subclasses set ``Config`` and implement ``_describe(image, xy)``; they may override ``_extract(image)`` (their
    own detector's keypoints with their own orientation, e.g. SIFT at SIFT keypoints) and ``_dense``. The
    underscored methods see the resized image and keypoints in its coordinates. ``_extract`` returns
    ``(xy, descriptors, scores)`` or, for keypoints that have a scale and orientation, ``(xy, descriptors, scores,
    {"scales": (N,) px, "oris": (N,) degrees})`` (:data:`KEYPOINT_ATTRS`, hloc's names and units), which
    ``extract`` returns as extra keys of the features dict, scales in the given image's pixels.
    """

    Config: ClassVar[type] = MethodConfig
    name: ClassVar[str] = ""
    binary: ClassVar[bool] = False

    def __init__(self, cfg: MethodConfig | None = None, **options):
        if cfg is not None and options:
            raise TypeError(f"give either a config or its fields as keywords, not both ({sorted(options)})")
        self.cfg = cfg if cfg is not None else self.Config(**options)
        if self.cfg.detector not in DETECTORS:
            raise ValueError(f"method {self.name!r}: detector={self.cfg.detector!r} is not one of {DETECTORS}")
        resize_longer_side(np.zeros((1, 1), np.uint8), self.cfg.resize)  # a bad size fails at construction

    @property
    def max_keypoints(self) -> int | None:
        return self.cfg.max_keypoints

    # ------------------------------------------------------------------ the interface
    def extract(self, image: np.ndarray) -> dict[str, np.ndarray]:
        im, s = resize_longer_side(image, self.cfg.resize)
        xy, desc, scores, *attrs = self._extract(im)
        feats = features_dict(image, scale_points(xy, (1.0 / s[0], 1.0 / s[1])), desc, scores)
        for key, v in (attrs[0] if attrs else {}).items():
            if key not in KEYPOINT_ATTRS:
                raise ValueError(f"method {self.name!r}: keypoint attribute {key!r} is not one of {KEYPOINT_ATTRS}")
            v = np.asarray(v, np.float32)
            # a scale in pixels grows with the image back to the given size (hloc: times the mean factor);
            # an orientation stays (exact for the aspect-preserving resize)
            feats[key] = v * np.float32((1.0 / s[0] + 1.0 / s[1]) / 2.0) if key == "scales" else v
        return feats

    def describe(self, image: np.ndarray, keypoints: np.ndarray) -> np.ndarray:
        im, s = resize_longer_side(image, self.cfg.resize)
        return self._describe(im, scale_points(keypoints, s))

    def dense(self, image: np.ndarray, stride: int) -> tuple[np.ndarray, np.ndarray]:
        xy = grid_points(image.shape[:2], stride)
        im, s = resize_longer_side(image, self.cfg.resize)
        return xy, self._dense(im, scale_points(xy, s))

    def config(self) -> dict[str, Any]:
        """The cache identity; ``resize`` enters only when set (so native-size caches keep their keys)."""
        out = {"name": self.name, "max_keypoints": self.cfg.max_keypoints, **self._config()}
        if self.cfg.resize is not None:
            out["resize"] = self.cfg.resize
        return out

    # ------------------------------------------------------------------ for subclasses
    def _extract(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        xy, scores = detect_keypoints(image, self.cfg.detector, self.cfg.max_keypoints,
                                      weights=self.cfg.superpoint_weights)
        return xy, self._describe(image, xy), scores

    def _describe(self, image: np.ndarray, xy: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _dense(self, image: np.ndarray, xy: np.ndarray) -> np.ndarray:
        return self._describe(image, xy)

    def _config(self) -> dict[str, Any]:
        return {"detector": self.cfg.detector, **self._sp_config()}

    def _sp_config(self) -> dict[str, Any]:
        # Only SuperPoint keypoints depend on the weights file: other detectors keep their cache keys unchanged.
        if self.cfg.detector != "superpoint":
            return {}
        w = self.cfg.superpoint_weights
        # a missing file is reported by the detector itself, with the SuperPoint wording
        return {"superpoint_weights": file_fingerprint(w) if w and Path(w).is_file() else w}
