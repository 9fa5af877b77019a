"""Keypoint-frame steering: each keypoint described in the image turned by its own detected orientation and resized
toward a canonical keypoint size, so that the descriptor of a dense CNN inherits the detector's rotation and scale
invariance, as SIFT's own descriptor does.

Not the paper's: CAPS describes each image once, as it is. Unlike the test-time frame search
(:mod:`capslight.features.frames`), steering looks at one image at a time: every keypoint gets one descriptor,
whatever it is matched against, so the descriptors can be exported for COLMAP or hloc like any other.

The image is described under a fixed grid of frames, ``rotation_bins`` rotations (every ``360 / rotation_bins``
degrees) times the given ``scales``; a keypoint with OpenCV angle ``theta`` (degrees, clockwise as displayed, the
convention of ``cv2.KeyPoint.angle``) and diameter ``size`` px takes the descriptors of the four frames around
``(theta, canonical_size / size)``, blended bilinearly in the angle and the log of the scale (so that a keypoint
whose orientation or size sits between two frames does not jump from one to the other). Turning the
image by ``+theta`` with :func:`capslight.features.frames.similarity_warp` (OpenCV's angle: counter-clockwise as
displayed) brings a keypoint's orientation to zero, since a counter-clockwise turn by ``a`` lowers every SIFT angle
by ``a``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import cv2
import numpy as np

from capslight.features.frames import similarity_warp, warp_points
from capslight.image import scale_points

__all__ = ["RECOMMENDED_STEERING", "STEERABLE_DETECTORS", "SteeringFrames", "steering_frames", "steer_assign",
           "describe_steered", "extract_steered"]

# detectors whose keypoints have an orientation and a size (cv2.KeyPoint), which steering needs
STEERABLE_DETECTORS = ("sift", "orb")

# the grid of `make eval-real STEER=1` and CAPS(steer=True): 8 turns (45 degrees apart), 7 scales a half octave apart
# (2x down to 1/4), SIFT's canonical diameter 5.2 px (docs/results/steering.md measures it)
RECOMMENDED_STEERING = {"rotation_bins": 8, "scales": (2.0, 1.41, 1.0, 0.71, 0.5, 0.35, 0.25), "canonical_size": 5.2}


class SteeringFrames:
    """The frame grid of steering: ``angles (R,)`` degrees and ``scales (S,)``; frame ``(r, s)`` turns the image by
    ``angles[r]`` and resizes it by ``scales[s]``."""

    def __init__(self, angles: np.ndarray, scales: np.ndarray, canonical_size: float):
        self.angles, self.scales, self.canonical_size = angles, scales, float(canonical_size)

    def __repr__(self) -> str:
        return (f"SteeringFrames(rotations={len(self.angles)}, scales={self.scales.tolist()}, "
                f"canonical_size={self.canonical_size:g})")


def steering_frames(rotation_bins: int, scales: Sequence[float] | None = None, canonical_size: float = 8.0,
                    key: str = "method") -> SteeringFrames:
    """The grid of :func:`describe_steered`: ``rotation_bins >= 1`` turns, ``scales`` (``None``: ``[1]``, no resizing,
    and ``canonical_size`` is not used). ``ValueError`` naming ``<key>.steer_rotation_bins`` / ``<key>.steer_scales``
    / ``<key>.steer_canonical_size`` for a bin count below 1 or above 64, an empty scale list, a scale outside
    [1/8, 8], or a canonical size that is not a positive finite number of pixels."""
    errors = []
    integer = isinstance(rotation_bins, int | np.integer) and not isinstance(rotation_bins, bool)
    if not integer or not 1 <= rotation_bins <= 64:
        errors.append(f"{key}.steer_rotation_bins={rotation_bins!r} must be an integer in [1, 64]")
    sc = [1.0] if scales is None else [float(s) for s in scales]
    if not sc or any(not math.isfinite(s) or not 1 / 8 <= s <= 8 for s in sc):
        errors.append(f"{key}.steer_scales={None if scales is None else list(scales)} must be a non-empty list of "
                      f"scales in [0.125, 8]")
    if not (isinstance(canonical_size, int | float) and math.isfinite(canonical_size) and canonical_size > 0):
        errors.append(f"{key}.steer_canonical_size={canonical_size!r} must be a positive number of pixels")
    if errors:
        raise ValueError("; ".join(errors))
    angles = np.arange(int(rotation_bins), dtype=np.float64) * (360.0 / int(rotation_bins))
    return SteeringFrames(angles, np.array(sorted(set(sc)), np.float64), canonical_size)


def steer_assign(oris_deg: np.ndarray, sizes: np.ndarray, frames: SteeringFrames
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Each keypoint's four frames and their blending weights: ``index (N, 4)`` int64 into the grid (frame ``(r,
    s)`` is ``s * R + r``) and ``weights (N, 4)`` float64 summing to 1, bilinear in the angle and in the log of the
    scale. The angles: the bins below and above ``oris_deg (N,)`` (any range, wrapped mod 360). The scales: the two
    on either side of ``canonical_size / sizes`` in log, the end one alone (weight 1) past either end; a lone
    scale has weight 1."""
    oris = np.mod(np.asarray(oris_deg, np.float64).reshape(-1), 360.0)
    size = np.asarray(sizes, np.float64).reshape(-1)
    if oris.shape != size.shape:
        raise ValueError(f"oris_deg {oris.shape} and sizes {size.shape} must be (N,) alike")
    if np.any(~np.isfinite(size)) or np.any(size <= 0):
        raise ValueError("keypoint sizes must be positive and finite (a detector without a scale cannot steer)")
    r = len(frames.angles)
    t = oris / (360.0 / r)
    lo = np.floor(t)
    frac = t - lo
    lo = lo.astype(np.int64) % r
    rot = np.stack([lo, (lo + 1) % r], axis=1)
    rot_w = np.stack([1.0 - frac, frac], axis=1)
    # the wanted scale's position on the (sorted) log-scale axis, clamped to its ends
    log_s = np.log(frames.scales)
    want = np.clip(np.log(frames.canonical_size / size), log_s[0], log_s[-1])
    if len(log_s) == 1:
        sc, sc_w = np.zeros((len(size), 2), np.int64), np.tile([1.0, 0.0], (len(size), 1))
    else:
        hi = np.clip(np.searchsorted(log_s, want, side="right"), 1, len(log_s) - 1)
        f = (want - log_s[hi - 1]) / (log_s[hi] - log_s[hi - 1])
        sc, sc_w = np.stack([hi - 1, hi], axis=1), np.stack([1.0 - f, f], axis=1)
    index = (sc[:, :, None] * r + rot[:, None, :]).reshape(-1, 4)
    weights = (sc_w[:, :, None] * rot_w[:, None, :]).reshape(-1, 4)
    return index, weights


def _frame(image: np.ndarray, xy: np.ndarray, angle: float, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """``image`` and its points ``xy (N, 2)`` turned by ``angle`` and resized by ``scale``: a shrink goes through
    ``cv2.INTER_AREA`` first (it averages the pixels that a bilinear warp would skip, so a descriptor at a quarter
    of the size is not of an aliased image), then the turn at scale 1."""
    if scale < 1.0:
        h, w = image.shape[:2]
        size = (max(1, round(w * scale)), max(1, round(h * scale)))
        image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
        xy = scale_points(xy, (size[0] / w, size[1] / h))
        scale = 1.0
    warped, m = similarity_warp(image, angle, scale)
    return warped, warp_points(xy, m)


def describe_steered(image: np.ndarray, xy: np.ndarray, oris_deg: np.ndarray, sizes: np.ndarray,
                     frames: SteeringFrames, describe: Callable[[np.ndarray, np.ndarray], np.ndarray],
                     keep_upright: bool = False) -> np.ndarray:
    """Steered descriptors ``(N, D)`` float32, unit-norm, of keypoints ``xy (N, 2)`` (pixels of ``image (H, W, 3)``)
    with OpenCV orientations ``oris_deg (N,)`` and diameters ``sizes (N,)``: for each frame of the grid that some
    keypoint needs, ``describe(warped_image, warped_xy (M, 2)) -> (M, D)`` once, for the keypoints that need it;
    each keypoint's descriptor is the blend of its four frames (:func:`steer_assign`), renormalised.

    ``keep_upright``: ``(N, 2 D)``, the steered descriptor beside the upright one (the same scale blend at the turn
    of zero, as if every orientation were 0), each unit-norm, the pair scaled by ``1 / sqrt(2)``. The upright half
    keeps the "up" of a gravity-aligned photo, which a detected orientation loses; the upright frames are part of
    the grid already, so it costs no forward pass."""
    xy = np.asarray(xy, np.float32).reshape(-1, 2)
    index, weights = steer_assign(oris_deg, sizes, frames)
    if len(xy) != len(index):
        raise ValueError(f"xy {xy.shape} and the {len(index)} orientations must be (N, ...) alike")
    blends = [(index, weights)]
    if keep_upright:
        blends.append(steer_assign(np.zeros(len(index)), sizes, frames))
    r = len(frames.angles)
    outs = None
    for f in range(r * len(frames.scales)):
        hits = [np.nonzero((idx == f) & (w > 0)) for idx, w in blends]
        need = np.unique(np.concatenate([rows for rows, _ in hits]))
        if len(need) == 0:
            continue
        warped, pts = _frame(image, xy[need], float(frames.angles[f % r]), float(frames.scales[f // r]))
        desc = np.asarray(describe(warped, pts), np.float32)
        if outs is None:
            outs = [np.zeros((len(xy), desc.shape[1]), np.float32) for _ in blends]
        for out, (rows, col), (_, w) in zip(outs, hits, blends):
            np.add.at(out, rows, desc[np.searchsorted(need, rows)] * w[rows, col][:, None].astype(np.float32))
    if outs is None:  # no keypoints
        empty = np.asarray(describe(image, xy[:0]), np.float32)
        return np.concatenate([empty] * len(blends), axis=1)
    outs = [o / np.maximum(np.linalg.norm(o, axis=1, keepdims=True), 1e-12) for o in outs]
    return outs[0] if len(outs) == 1 else np.concatenate(outs, axis=1) / np.float32(np.sqrt(2.0))


def extract_steered(image: np.ndarray, detector: str, max_keypoints: int | None, frames: SteeringFrames,
                    describe: Callable[[np.ndarray, np.ndarray], np.ndarray], keep_upright: bool = False
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """Detect ``detector``'s keypoints (one of :data:`STEERABLE_DETECTORS`, the strongest ``max_keypoints``) in
    ``image (H, W, 3)`` and describe them steered (:func:`describe_steered`).

    Returns ``xy (N, 2)`` f32, ``descriptors (N, D)`` (``(N, 2 D)`` with ``keep_upright``), ``responses (N,)`` and
    the keypoint attributes hloc writes (:func:`capslight.keypoints.detectors.cv_keypoint_arrays`)."""
    from capslight.keypoints.detectors import cv_keypoint_arrays, detect_cv

    if detector not in STEERABLE_DETECTORS:
        raise ValueError(f"steering needs keypoints with an orientation and a size, a detector of "
                         f"{STEERABLE_DETECTORS}; got {detector!r}")
    kps = detect_cv(image, detector, max_keypoints)
    xy, responses, attrs = cv_keypoint_arrays(kps)
    # OpenCV's angle and size as detected: attrs' oris are wrapped to [-180, 180) and rounded to float32
    angle = np.array([k.angle for k in kps], np.float64)
    size = np.array([k.size for k in kps], np.float64)
    return xy, describe_steered(image, xy, angle, size, frames, describe, keep_upright), responses, attrs
