"""Keypoint detectors and the classical descriptors used as baselines (SIFT, RootSIFT, ORB, dense SIFT).

All coordinates follow ``capslight.geometry``: pixel centres at integer coordinates, which is also OpenCV's
keypoint convention, so OpenCV keypoints are used as they are.

Detectors: ``sift`` and ``orb`` (OpenCV), ``harris``, ``gftt`` (Shi-Tomasi) and ``hessian`` / ``dog``
(kornia response maps + non-maximum suppression), ``grid`` (a regular grid), ``superpoint``
(:mod:`capslight.evaluation.superpoint`) from a local weights file: nothing can be downloaded here, so without
``weights=<path>`` it raises a ``ValueError`` saying ``needs weights=<path>``.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import cv2
import numpy as np
import torch

__all__ = [
    "DETECTORS",
    "read_image",
    "to_gray",
    "detect_keypoints",
    "detect_cv",
    "grid_points",
    "sift_describe",
    "orb_describe",
    "rootsift",
    "unique_locations",
    "SIFT_DEFAULT_SIZE",
]

DETECTORS = ("sift", "orb", "harris", "gftt", "hessian", "dog", "grid", "superpoint")
SIFT_DEFAULT_SIZE = 12.0  # keypoint diameter used to describe points that carry no scale (grid / foreign detectors)


def read_image(path: str | Path) -> np.ndarray:
    """Read an image file as ``(H, W, 3)`` uint8 RGB; ``ValueError`` naming the file when it cannot be decoded."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"image file not found: {path}")
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError(f"cannot decode image file: {path}")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def to_gray(image: np.ndarray) -> np.ndarray:
    """``(H, W, 3)`` RGB or ``(H, W)`` uint8 -> ``(H, W)`` uint8 grey."""
    if image.dtype != np.uint8:
        raise ValueError(f"image must be uint8; got {image.dtype}")
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    raise ValueError(f"image must be (H, W, 3) RGB or (H, W); got shape {image.shape}")


def _top_k(kpts: np.ndarray, scores: np.ndarray, max_keypoints: int | None, extra=None):
    if max_keypoints is not None and len(scores) > max_keypoints:
        order = np.argsort(-scores, kind="stable")[:max_keypoints]
        kpts, scores = kpts[order], scores[order]
        extra = [extra[i] for i in order] if extra is not None else None
    return kpts, scores, extra


def detect_cv(image: np.ndarray, method: str = "sift", max_keypoints: int | None = 2048,
              **options) -> list[cv2.KeyPoint]:
    """OpenCV keypoints (with scale and orientation) of ``sift`` or ``orb``, the strongest ``max_keypoints``."""
    gray = to_gray(image)
    if method == "sift":
        det = cv2.SIFT_create(nfeatures=0, contrastThreshold=options.get("contrast_threshold", 0.04))
    elif method == "orb":
        det = cv2.ORB_create(nfeatures=max_keypoints or 100_000, fastThreshold=options.get("fast_threshold", 20))
    else:
        raise ValueError(f"detect_cv method={method!r} is not sift|orb")
    kps = list(det.detect(gray, None))
    # Sorting by response ourselves (OpenCV's nfeatures retains ties) makes max_keypoints exact.
    kps.sort(key=lambda k: -k.response)
    return kps[:max_keypoints] if max_keypoints is not None else kps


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
        from capslight.evaluation.superpoint import superpoint_keypoints

        return superpoint_keypoints(image, weights, max_keypoints)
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


def rootsift(desc: np.ndarray, eps: float = 1e-7) -> np.ndarray:
    """RootSIFT (Arandjelovic & Zisserman 2012): L1-normalise, square root; the result has unit L2 norm."""
    desc = desc.astype(np.float32)
    desc = desc / (np.abs(desc).sum(axis=1, keepdims=True) + eps)
    return np.sqrt(desc)


def unique_locations(kps: list[cv2.KeyPoint]) -> list[cv2.KeyPoint]:
    """Keep the first (strongest, for a response-sorted list) of keypoints sharing a location: SIFT returns one
    keypoint per dominant orientation, and a location-only describer cannot tell them apart."""
    seen: set[tuple[int, int]] = set()
    out = []
    for k in kps:
        key = (round(k.pt[0] * 1000), round(k.pt[1] * 1000))
        if key not in seen:
            seen.add(key)
            out.append(k)
    return out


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
            self._store[k] = unique_locations(detect_cv(image, "sift", None))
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
