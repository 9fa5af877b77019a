"""Image transforms for pose pairs: resize/crop with intrinsics, deterministic colour jitter, normalisation.

Every random choice takes an explicit ``numpy.random.Generator`` so that a sample is a pure function of
``(seed, epoch, index)`` and does not depend on which worker made it.
"""

from __future__ import annotations

import cv2
import numpy as np

from capslight.image import IMAGENET_MEAN, IMAGENET_STD, normalize, normalize_np, to_tensor

__all__ = [
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "normalize",
    "normalize_np",
    "to_tensor",
    "resize_crop",
    "scale_intrinsics",
    "transform_points",
    "color_jitter",
]

# The image conversions live in capslight.image (one home); re-exported here for the transforms' users.


def scale_intrinsics(K: np.ndarray, sx: float, sy: float) -> np.ndarray:
    """Intrinsics of an image resized by ``(sx, sy)``: ``f' = f s``, ``c' = (c + 0.5) s - 0.5``.

    The half-pixel terms follow from the pixel-centre convention of ``capslight.geometry``.
    """
    K = np.asarray(K, np.float64).copy()
    K[0, :] *= sx
    K[1, :] *= sy
    K[0, 2] += 0.5 * sx - 0.5
    K[1, 2] += 0.5 * sy - 0.5
    return K


def resize_crop(
    image: np.ndarray,
    K: np.ndarray,
    size_hw: tuple[int, int],
    depth: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, tuple[float, float, float, float]]:
    """Resize (preserving the aspect ratio, scale to cover) then centre-crop to ``size_hw``.

    Args:
        image: uint8 ``(H, W, 3)``.
        K: ``(3, 3)`` intrinsics of ``image``.
        size_hw: target ``(H', W')``.
        depth: optional ``(H, W)`` depth, resized with nearest neighbour (interpolating across a depth edge
            would invent surfaces).

    Returns:
        ``(image', K', depth', (sx, sy, ox, oy))`` with ``x' = x * s + (s - 1) / 2 - o`` the map from original
        pixel coordinates to output coordinates (``sx == sy``).
    """
    h, w = image.shape[:2]
    th, tw = size_hw
    s = max(th / h, tw / w)
    nh, nw = max(th, round(h * s)), max(tw, round(w * s))
    sx, sy = nw / w, nh / h
    ox, oy = (nw - tw) // 2, (nh - th) // 2
    if (nh, nw) != (h, w):
        interp = cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR
        image = cv2.resize(image, (nw, nh), interpolation=interp)
        if depth is not None:
            depth = cv2.resize(depth.astype(np.float32), (nw, nh), interpolation=cv2.INTER_NEAREST)
    image = np.ascontiguousarray(image[oy : oy + th, ox : ox + tw])
    if depth is not None:
        depth = np.ascontiguousarray(depth[oy : oy + th, ox : ox + tw])
    K2 = scale_intrinsics(K, sx, sy)
    K2[0, 2] -= ox
    K2[1, 2] -= oy
    return image, K2, depth, (sx, sy, float(ox), float(oy))


def transform_points(xy: np.ndarray, params: tuple[float, float, float, float]) -> np.ndarray:
    """Map original pixel coordinates ``(M, 2)`` through :func:`resize_crop`'s ``(sx, sy, ox, oy)``."""
    sx, sy, ox, oy = params
    out = np.empty_like(xy, dtype=np.float32)
    out[:, 0] = (xy[:, 0] + 0.5) * sx - 0.5 - ox
    out[:, 1] = (xy[:, 1] + 0.5) * sy - 0.5 - oy
    return out


def _gray(image: np.ndarray) -> np.ndarray:
    # ITU-R 601 luma, the weights torchvision's rgb_to_grayscale uses.
    return image[..., 0] * 0.299 + image[..., 1] * 0.587 + image[..., 2] * 0.114


def color_jitter(
    image: np.ndarray,
    rng: np.random.Generator,
    brightness: float = 1.0,
    contrast: float = 1.0,
    saturation: float = 1.0,
    hue: float = 0.4,
) -> np.ndarray:
    """torchvision-style colour jitter of float32 ``(H, W, 3)`` RGB in [0, 1], factors drawn from ``rng``.

    As ``torchvision.transforms.ColorJitter``: brightness/contrast/saturation factors uniform in
    ``[max(0, 1 - v), 1 + v]``, hue shift uniform in ``[-hue, hue]`` (fraction of the hue circle), applied in a
    random order, each followed by clipping to [0, 1]. Written with numpy/OpenCV so it costs the same in the main
    process and in workers (torch's per-op threading made it ~20x slower on a busy 2-core machine).
    """
    if not 0 <= hue <= 0.5:
        raise ValueError(f"hue must be in [0, 0.5]; got {hue}")
    if image.dtype != np.float32 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image must be float32 (H, W, 3); got {image.dtype} {image.shape}")
    ops = []
    if brightness > 0:
        f = rng.uniform(max(0.0, 1 - brightness), 1 + brightness)
        ops.append(lambda im, f=f: im * np.float32(f))
    if contrast > 0:
        f = rng.uniform(max(0.0, 1 - contrast), 1 + contrast)
        ops.append(lambda im, f=f: im * np.float32(f) + np.float32((1 - f) * _gray(im).mean()))
    if saturation > 0:
        f = rng.uniform(max(0.0, 1 - saturation), 1 + saturation)
        ops.append(lambda im, f=f: im * np.float32(f) + (np.float32(1 - f) * _gray(im))[..., None])
    if hue > 0:
        f = rng.uniform(-hue, hue)

        def _hue(im, f=f):
            hsv = cv2.cvtColor(np.ascontiguousarray(im), cv2.COLOR_RGB2HSV)  # float32: H in [0, 360)
            hsv[..., 0] = np.mod(hsv[..., 0] + np.float32(f * 360.0), 360.0)
            return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)

        ops.append(_hue)
    image = image.copy()
    for i in rng.permutation(len(ops)):
        image = np.clip(ops[i](image), 0.0, 1.0, dtype=np.float32)
    return image
