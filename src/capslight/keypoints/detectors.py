"""Keypoint detectors: one entry point, :func:`detect_keypoints`, for the CAPS API, the feature methods and the
benchmarks.

All coordinates follow ``capslight.geometry``: pixel centres at integer coordinates, which is also OpenCV's
keypoint convention, so OpenCV keypoints are used as they are.

Detectors: ``sift`` (:mod:`capslight.keypoints.sift`) and ``orb`` (OpenCV), ``harris``, ``gftt`` (Shi-Tomasi)
and ``hessian`` / ``dog`` (kornia response maps + non-maximum suppression), ``grid`` (a regular grid),
``superpoint`` (:mod:`capslight.keypoints.superpoint`) from a local weights file: nothing can be downloaded here,
so without ``weights=<path>`` it raises a ``ValueError`` saying ``needs weights=<path>``.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch

from capslight.image import to_gray
from capslight.keypoints.sift import SiftDetector

__all__ = ["DETECTORS", "detect_keypoints", "detect_cv", "cv_keypoint_arrays", "grid_points"]

DETECTORS = ("sift", "orb", "harris", "gftt", "hessian", "dog", "grid", "superpoint", "disk", "aliked")


def _top_k(kpts: np.ndarray, scores: np.ndarray, max_keypoints: int | None, extra=None):
    if max_keypoints is not None and len(scores) > max_keypoints:
        order = np.argsort(-scores, kind="stable")[:max_keypoints]
        kpts, scores = kpts[order], scores[order]
        extra = [extra[i] for i in order] if extra is not None else None
    return kpts, scores, extra


def detect_cv(image: np.ndarray, method: str = "sift", max_keypoints: int | None = 2048,
              **options) -> list[cv2.KeyPoint]:
    """OpenCV keypoints (with scale and orientation) of ``sift`` or ``orb``, the strongest ``max_keypoints``.

    ``sift``: :class:`~capslight.keypoints.sift.SiftDetector` (its options as keywords, evaluation default)."""
    if method == "sift":
        return SiftDetector(max_keypoints, **options).cv_keypoints(image)
    if method != "orb":
        raise ValueError(f"detect_cv method={method!r} is not sift|orb")
    det = cv2.ORB_create(nfeatures=max_keypoints or 100_000, fastThreshold=options.get("fast_threshold", 20))
    kps = list(det.detect(to_gray(image), None))
    # Sorting by response ourselves (OpenCV's nfeatures retains ties) makes max_keypoints exact.
    kps.sort(key=lambda k: -k.response)
    return kps[:max_keypoints] if max_keypoints is not None else kps


def cv_keypoint_arrays(kps: list[cv2.KeyPoint]) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """OpenCV keypoints as arrays: ``xy (N, 2)`` f32, ``responses (N,)`` f32 and the keypoint attributes hloc writes,
    ``{"scales": (N,), "oris": (N,)}`` f32 (:meth:`capslight.features.methods.FeatureMethod._extract`).

    ``scales`` is OpenCV's ``size / 2`` (for SIFT the blob's sigma, COLMAP's scale; hloc's ORB extractor does
    the same); ``oris`` is OpenCV's ``angle`` in degrees wrapped to [-180, 180): the convention of the
    orientation hloc's SIFT writes (pycolmap's, in degrees), which OpenCV's SIFT and ORB angles already follow
    (checked against ``pycolmap.Sift`` in tests/features/test_peers.py)."""
    xy = np.array([k.pt for k in kps], np.float32).reshape(-1, 2)
    oris = np.mod(np.array([k.angle for k in kps], np.float64) + 180.0, 360.0) - 180.0
    attrs = {"scales": np.array([k.size / 2.0 for k in kps], np.float32), "oris": oris.astype(np.float32)}
    return xy, np.array([k.response for k in kps], np.float32), attrs


def grid_points(image_hw: tuple[int, int], step: float, offset: float | None = None) -> np.ndarray:
    """Regular grid ``(N, 2)`` float32 of pixel coordinates with the given step, starting at ``offset`` (default
    ``step / 2 - 0.5``: the centres of ``step x step`` cells)."""
    h, w = image_hw
    if step <= 0:
        raise ValueError(f"grid step={step} must be > 0")
    off = step / 2.0 - 0.5 if offset is None else offset
    xs = np.arange(off, w - 0.5, step, dtype=np.float32)
    ys = np.arange(off, h - 0.5, step, dtype=np.float32)
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def _nms_response(resp: torch.Tensor, max_keypoints: int | None, nms_radius: int, border: int):
    """Keypoints at local maxima of a response map ``(H, W)``: returns ``(N, 2)`` xy, ``(N,)`` scores."""
    r = resp[None, None]
    k = 2 * nms_radius + 1
    is_max = r == torch.nn.functional.max_pool2d(r, k, stride=1, padding=nms_radius)
    mask = is_max[0, 0] & (resp > 0)
    if border > 0:
        mask[:border] = False
        mask[-border:] = False
        mask[:, :border] = False
        mask[:, -border:] = False
    ys, xs = mask.nonzero(as_tuple=True)
    scores = resp[ys, xs]
    kpts = torch.stack([xs, ys], 1).float().numpy()
    kpts, scores, _ = _top_k(kpts, scores.numpy(), max_keypoints)
    return kpts.astype(np.float32), scores.astype(np.float32)


def detect_keypoints(
    image: np.ndarray,
    method: str = "sift",
    max_keypoints: int | None = 2048,
    *,
    nms_radius: int = 3,
    grid_step: float = 8.0,
    weights: str | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Detect keypoints in ``image (H, W, 3)`` uint8 RGB; ``weights``: the SuperPoint state-dict file.

    Returns:
        ``(N, 2)`` float32 pixel coordinates and ``(N,)`` float32 scores, strongest first, ``N <= max_keypoints``.
    """
    if method not in DETECTORS:
        raise ValueError(f"detector {method!r} is not one of {DETECTORS}")
    if method in ("sift", "orb"):
        kps = detect_cv(image, method, max_keypoints)
        xy = np.array([k.pt for k in kps], np.float32).reshape(-1, 2)
        return xy, np.array([k.response for k in kps], np.float32)
    if method == "grid":
        xy = grid_points(image.shape[:2], grid_step)
        return xy[:max_keypoints] if max_keypoints else xy, np.ones(min(len(xy), max_keypoints or len(xy)), np.float32)
    if method == "superpoint":
        if weights is None or not Path(weights).is_file():
            raise ValueError(
                "detector 'superpoint' needs weights=<path> to a SuperPoint state dict (none can be downloaded "
                f"here; method.superpoint_weights=PATH in the eval config); got weights={weights!r}"
            )
        from capslight.keypoints.superpoint import superpoint_keypoints

        return superpoint_keypoints(image, weights, max_keypoints)
    if method in ("disk", "aliked"):  # learned, with the weights of the peers extra (capslight.keypoints.learned)
        from capslight.keypoints.learned import detect_learned

        return detect_learned(image, method, max_keypoints)
    import kornia.feature as KF

    gray = torch.from_numpy(to_gray(image)).float()[None, None] / 255.0
    if method == "harris":
        resp = KF.harris_response(gray, k=0.04, grads_mode="sobel")
    elif method == "gftt":
        resp = KF.gftt_response(gray, grads_mode="sobel")
    elif method == "hessian":
        resp = KF.hessian_response(gray, grads_mode="sobel").abs()
    else:  # dog at one octave: difference of two Gaussian blurs, absolute response
        import kornia.filters as KFi

        resp = (KFi.gaussian_blur2d(gray, (9, 9), (1.6, 1.6)) - KFi.gaussian_blur2d(gray, (13, 13), (2.26, 2.26))).abs()
    return _nms_response(resp[0, 0], max_keypoints, nms_radius, border=4)
