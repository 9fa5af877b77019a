"""Pixel conventions and two-view geometry, stated once for the whole project.

Conventions (tested in ``tests/test_geometry.py``):

* A point ``(x, y)`` is in **pixels** of the image it belongs to, **origin at the centre of the top-left
  pixel**: the centre of pixel (row i, column j) is ``(x, y) = (j, i)``; the image covers
  ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``.
* A feature map of stride ``s`` has cell ``(i, j)`` centred on image pixel
  ``(s * j + (s - 1) / 2, s * i + (s - 1) / 2)`` (it pools pixels ``s*j .. s*j + s - 1``).
  Feature-map coordinates are converted with :func:`image_to_feature`.
* Sampling uses ``grid_sample(..., align_corners=False)`` with the image-size normalisation of
  :func:`pixel_to_normalized`: with ``align_corners=False`` the normalised range [-1, 1] spans the *edges* of the
  image, so the same normalised grid addresses the same physical point in the image and in every feature map whose
  size is the image size divided by its stride. This is why one convention serves all levels.
* ``K`` maps camera coordinates to pixels in this convention; ``T_0to1`` maps camera-0 coordinates to camera-1
  coordinates (``X1 = R X0 + t``); ``F`` maps a point of image 0 to its epipolar line in image 1
  (``x1^T F x0 = 0``).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F_nn
from kornia.geometry.conversions import convert_points_to_homogeneous
from kornia.geometry.epipolar import fundamental_from_projections

ALIGN_CORNERS = False  # see the module docstring: used by every grid_sample in capslight

__all__ = [
    "ALIGN_CORNERS",
    "pixel_to_normalized",
    "normalized_to_pixel",
    "image_to_feature",
    "feature_to_image",
    "sample_at_pixels",
    "fundamental_from_pose",
    "epipolar_lines",
    "point_line_distance",
    "relative_pose",
    "check_points_inside",
]


def pixel_to_normalized(xy: torch.Tensor, size_hw: tuple[int, int]) -> torch.Tensor:
    """Pixel coordinates ``(..., 2)`` to ``grid_sample`` coordinates for ``align_corners=False``.

    ``u = (2 x + 1) / W - 1``: pixel centre 0 maps to ``-1 + 1/W`` and the left image edge (x = -0.5) to -1.
    """
    h, w = size_hw
    scale = xy.new_tensor([2.0 / w, 2.0 / h])
    return (xy + 0.5) * scale - 1.0


def normalized_to_pixel(uv: torch.Tensor, size_hw: tuple[int, int]) -> torch.Tensor:
    """Inverse of :func:`pixel_to_normalized`."""
    h, w = size_hw
    scale = uv.new_tensor([w / 2.0, h / 2.0])
    return (uv + 1.0) * scale - 0.5


def image_to_feature(xy: torch.Tensor, stride: int) -> torch.Tensor:
    """Image pixel coordinates to feature-map cell coordinates of a map with the given stride."""
    return (xy - (stride - 1) / 2.0) / stride


def feature_to_image(uv: torch.Tensor, stride: int) -> torch.Tensor:
    """Feature-map cell coordinates to image pixel coordinates (inverse of :func:`image_to_feature`)."""
    return uv * stride + (stride - 1) / 2.0


def sample_at_pixels(fmap: torch.Tensor, xy: torch.Tensor, image_hw: tuple[int, int]) -> torch.Tensor:
    """Bilinearly sample a feature map at image pixel coordinates.

    Args:
        fmap: ``(B, C, h, w)`` feature map covering an image of size ``image_hw`` (``h = H / stride``).
        xy: ``(B, N, 2)`` pixel coordinates in the image.
        image_hw: ``(H, W)`` of the image that ``xy`` refers to.

    Returns:
        ``(B, N, C)`` features. At a cell centre this is exactly the map value there.
    """
    if fmap.ndim != 4 or xy.ndim != 3 or xy.shape[-1] != 2:
        raise ValueError(
            f"fmap must be (B, C, h, w) and xy (B, N, 2); got fmap {tuple(fmap.shape)}, xy {tuple(xy.shape)}"
        )
    if fmap.shape[0] != xy.shape[0]:
        raise ValueError(f"batch sizes differ: fmap has {fmap.shape[0]}, xy has {xy.shape[0]}")
    grid = pixel_to_normalized(xy, image_hw).to(fmap.dtype).unsqueeze(2)  # (B, N, 1, 2)
    out = F_nn.grid_sample(fmap, grid, mode="bilinear", padding_mode="border", align_corners=ALIGN_CORNERS)
    return out.squeeze(3).transpose(1, 2)


def relative_pose(T_w2c0: torch.Tensor, T_w2c1: torch.Tensor) -> torch.Tensor:
    """``T_0to1 = T_w2c1 @ inv(T_w2c0)`` for world-to-camera poses ``(..., 4, 4)``."""
    return T_w2c1 @ torch.linalg.inv(T_w2c0)


def fundamental_from_pose(K0: torch.Tensor, K1: torch.Tensor, T_0to1: torch.Tensor) -> torch.Tensor:
    """Fundamental matrix ``(B, 3, 3)`` with ``x1^T F x0 = 0`` from intrinsics ``(B, 3, 3)`` and ``T_0to1 (B, 4, 4)``.

    Uses kornia's projection-matrix formula with ``P0 = K0 [I | 0]`` and ``P1 = K1 [R | t]``; normalised to unit
    Frobenius norm (the scale of F does not change point-to-line distances).
    """
    for name, t, shape in (("K0", K0, (3, 3)), ("K1", K1, (3, 3)), ("T_0to1", T_0to1, (4, 4))):
        if t.shape[-2:] != shape:
            raise ValueError(f"{name} must be (B, {shape[0]}, {shape[1]}); got {tuple(t.shape)}")
        if not torch.isfinite(t).all():
            raise ValueError(f"{name} has non-finite values")
    eye = torch.eye(3, 4, dtype=K0.dtype, device=K0.device).expand(*K0.shape[:-2], 3, 4)
    P0 = K0 @ eye
    P1 = K1 @ T_0to1[..., :3, :]
    Fm = fundamental_from_projections(P0, P1)
    return Fm / Fm.flatten(-2).norm(dim=-1).clamp_min(1e-12)[..., None, None]


def epipolar_lines(Fm: torch.Tensor, x0: torch.Tensor) -> torch.Tensor:
    """Epipolar lines ``(B, N, 3)`` in image 1 of points ``x0 (B, N, 2)`` of image 0: ``l = F x0``."""
    return convert_points_to_homogeneous(x0) @ Fm.transpose(-1, -2)


def point_line_distance(x1: torch.Tensor, lines: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    """Unsigned distance ``(B, N)`` in pixels of points ``x1 (B, N, 2)`` to lines ``(B, N, 3)`` (a x + b y + c = 0)."""
    num = (lines[..., 0] * x1[..., 0] + lines[..., 1] * x1[..., 1] + lines[..., 2]).abs()
    # eps inside the sqrt keeps the gradient finite for a degenerate line (a = b = 0).
    return num / torch.sqrt(lines[..., 0] ** 2 + lines[..., 1] ** 2 + eps)


def check_points_inside(name: str, xy: torch.Tensor, size_hw: tuple[int, int], tol: float = 1e-3) -> None:
    """Raise ``ValueError`` naming ``name`` if a point of ``(B, N, 2)`` is outside ``[-0.5, W-0.5] x [-0.5, H-0.5]``."""
    h, w = size_hw
    if not torch.isfinite(xy).all():
        raise ValueError(f"{name} has non-finite coordinates")
    bad = (xy[..., 0] < -0.5 - tol) | (xy[..., 0] > w - 0.5 + tol) | (xy[..., 1] < -0.5 - tol) | (
        xy[..., 1] > h - 0.5 + tol
    )
    if bad.any():
        idx = bad.nonzero()[0].tolist()
        raise ValueError(
            f"{name} has {int(bad.sum())} point(s) outside the {w}x{h} image, e.g. index {idx}: "
            f"{xy[tuple(idx)].tolist()}"
        )
