"""Images in one place: reading, grey, tensors, ImageNet normalisation and the preprocessing resize.

Every other module takes its images from here (uint8 ``(H, W, 3)`` RGB numpy arrays unless stated), so detectors,
descriptors, benchmarks and training agree on the channel order and on the pixel convention of
``capslight.geometry`` (pixel centres at integer coordinates).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch

__all__ = [
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "read_image",
    "to_gray",
    "to_tensor",
    "normalize",
    "normalize_np",
    "resize_longer_side",
    "list_images",
    "IMAGE_EXTS",
    "scale_points",
]

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
IMAGE_EXTS = (".jpg", ".jpeg", ".png", ".ppm", ".bmp", ".tif", ".tiff")


def read_image(path: str | Path) -> np.ndarray:
    """Read an image file as ``(H, W, 3)`` uint8 RGB; ``ValueError`` naming the file when it cannot be decoded.

    The pixels are read as stored, an EXIF orientation tag ignored: COLMAP (pycolmap) and hloc read them so, and
    keypoints, poses and intrinsics from them refer to that raster (OpenCV alone would turn the image upright).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"image file not found: {path}")
    img = cv2.imread(str(path), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
    if img is None:
        raise ValueError(f"cannot decode image file: {path}")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def list_images(image_dir: str | Path, min_count: int = 1, purpose: str = "") -> list[str]:
    """Relative paths (posix) of the images (:data:`IMAGE_EXTS`) under ``image_dir``, sorted; at least
    ``min_count`` of them (``purpose`` says why in the error, e.g. ``"SfM"``)."""
    image_dir = Path(image_dir)
    if not image_dir.is_dir():
        raise ValueError(f"image folder not found: {image_dir}")
    names = sorted(p.relative_to(image_dir).as_posix() for p in image_dir.rglob("*")
                   if p.suffix.lower() in IMAGE_EXTS and p.is_file())
    if len(names) < min_count:
        raise ValueError(f"{purpose + ' needs' if purpose else 'need'} at least {min_count} image(s) "
                         f"({', '.join(IMAGE_EXTS)}) in {image_dir}; found {len(names)}")
    return names


def to_gray(image: np.ndarray) -> np.ndarray:
    """``(H, W, 3)`` RGB or ``(H, W)`` uint8 -> ``(H, W)`` uint8 grey."""
    if image.dtype != np.uint8:
        raise ValueError(f"image must be uint8; got {image.dtype}")
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    raise ValueError(f"image must be (H, W, 3) RGB or (H, W); got shape {image.shape}")


def to_tensor(image: np.ndarray) -> torch.Tensor:
    """uint8 ``(H, W, 3)`` RGB to float32 ``(3, H, W)`` in [0, 1]."""
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"image must be uint8 (H, W, 3); got {image.dtype} {image.shape}")
    return torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1).float().div_(255.0)


def normalize(image: torch.Tensor) -> torch.Tensor:
    """ImageNet normalisation of ``(..., 3, H, W)`` in [0, 1]."""
    mean = image.new_tensor(IMAGENET_MEAN)[:, None, None]
    std = image.new_tensor(IMAGENET_STD)[:, None, None]
    return (image - mean) / std


def normalize_np(image: np.ndarray) -> torch.Tensor:
    """float32 ``(H, W, 3)`` in [0, 1] -> ImageNet-normalised ``(3, H, W)`` tensor."""
    mean = np.asarray(IMAGENET_MEAN, np.float32)
    std = np.asarray(IMAGENET_STD, np.float32)
    return torch.from_numpy(np.ascontiguousarray(((image - mean) / std).transpose(2, 0, 1)))


def resize_longer_side(image: np.ndarray, size: int | None) -> tuple[np.ndarray, tuple[float, float]]:
    """Resize ``image (H, W[, 3])`` so that its longer side is ``size`` px (LightGlue / glue-factory's
    preprocessing ``resize``); ``None`` keeps the native size.

    Returns the image and the scales ``(sx, sy) = (W' / W, H' / H)``; points map as
    :func:`scale_points` (the pixel-centre convention of ``capslight.geometry``).
    """
    if size is None:
        return image, (1.0, 1.0)
    if size <= 0:
        raise ValueError(f"resize={size} must be > 0 (or None for the native size)")
    h, w = image.shape[:2]
    s = size / max(h, w)
    nh, nw = max(1, round(h * s)), max(1, round(w * s))
    if (nh, nw) == (h, w):
        return image, (1.0, 1.0)
    # INTER_AREA when shrinking (no aliasing), linear when enlarging
    interp = cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR
    return cv2.resize(image, (nw, nh), interpolation=interp), (nw / w, nh / h)


def scale_points(xy: np.ndarray, scales: tuple[float, float]) -> np.ndarray:
    """``xy (N, 2)`` of an image to the image resized by ``scales = (sx, sy)``: ``x' = (x + 0.5) s - 0.5``.

    The inverse map is ``scale_points(xy', (1 / sx, 1 / sy))``."""
    sx, sy = scales
    xy = np.asarray(xy, np.float32).reshape(-1, 2)
    if sx == 1.0 and sy == 1.0:
        return xy
    s = np.array([sx, sy], np.float32)
    return ((xy + 0.5) * s - 0.5).astype(np.float32)
