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
* The authors' convention (``model.pixel_convention=reference``, the ``align_corners=True`` argument of the
  functions below) keeps pixel centres at integers but normalises by ``(W - 1) / 2``: ``u = 2 x / (W - 1) - 1``,
  so ``u = -1`` and ``u = 1`` are the centres of the first and last pixel *and* of the first and last cell of every
  feature map (``grid_sample(..., align_corners=True)``). Cell ``j`` of a map of ``w`` cells over ``W`` pixels is
  then centred on pixel ``j (W - 1) / (w - 1)``, not ``s j + (s - 1) / 2``: the levels disagree by up to half a
  cell at the borders, and points outside the cell centres' hull are sampled with zero padding.
* ``K`` maps camera coordinates to pixels in this convention; ``T_0to1`` maps camera-0 coordinates to camera-1
  coordinates (``X1 = R X0 + t``); ``F`` maps a point of image 0 to its epipolar line in image 1
  (``x1^T F x0 = 0``).
* Depth is z along the optical axis of its camera (not the ray length), 0 where unknown. :func:`warp_depth` is the
  one place that moves points between views with depth (training ground truth, the shards evaluation, the synth
  overlap); each caller passes its own tolerance and depth lookup explicitly.
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np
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
    "sample_depth",
    "warp_depth",
    "check_points_inside",
]

_Pose = TypeVar("_Pose", torch.Tensor, np.ndarray)


def pixel_to_normalized(xy: torch.Tensor, size_hw: tuple[int, int],
                        align_corners: bool = ALIGN_CORNERS) -> torch.Tensor:
    """Pixel coordinates ``(..., 2)`` to ``grid_sample`` coordinates of the same ``align_corners``.

    ``align_corners=False`` (capslight): ``u = (2 x + 1) / W - 1``: pixel centre 0 maps to ``-1 + 1/W`` and the left
    image edge (x = -0.5) to -1. ``True`` (the authors'): ``u = (x - c) / c`` with ``c = (W - 1) / 2``: pixel centre 0
    maps to -1 and pixel centre ``W - 1`` to 1 (their ``CAPSNet.normalize``, in its order of operations).
    """
    h, w = size_hw
    if align_corners:
        c = xy.new_tensor([(w - 1) / 2.0, (h - 1) / 2.0])
        return (xy - c) / c
    scale = xy.new_tensor([2.0 / w, 2.0 / h])
    return (xy + 0.5) * scale - 1.0


def normalized_to_pixel(uv: torch.Tensor, size_hw: tuple[int, int],
                        align_corners: bool = ALIGN_CORNERS) -> torch.Tensor:
    """Inverse of :func:`pixel_to_normalized` (``True``: ``x = u c + c``, the authors' ``denormalize``)."""
    h, w = size_hw
    if align_corners:
        c = uv.new_tensor([(w - 1) / 2.0, (h - 1) / 2.0])
        return uv * c + c
    scale = uv.new_tensor([w / 2.0, h / 2.0])
    return (uv + 1.0) * scale - 0.5


def _cells_per_pixel(stride: int, map_hw: tuple[int, int] | None, like: torch.Tensor) -> torch.Tensor:
    # align_corners=True: cell j of w cells sits at pixel j (W - 1) / (w - 1), W = w * stride (a 1-cell side: at 0)
    if map_hw is None:
        raise ValueError("align_corners=True needs map_hw: a cell's pixel depends on the map's size")
    h, w = map_hw
    return like.new_tensor([(w - 1) / max(w * stride - 1, 1), (h - 1) / max(h * stride - 1, 1)])


def image_to_feature(xy: torch.Tensor, stride: int, align_corners: bool = ALIGN_CORNERS,
                     map_hw: tuple[int, int] | None = None) -> torch.Tensor:
    """Image pixel coordinates to feature-map cell coordinates of a map with the given stride (``align_corners=True``:
    of the ``map_hw`` map over ``map_hw * stride`` pixels)."""
    if align_corners:
        return xy * _cells_per_pixel(stride, map_hw, xy)
    return (xy - (stride - 1) / 2.0) / stride


def feature_to_image(uv: torch.Tensor, stride: int, align_corners: bool = ALIGN_CORNERS,
                     map_hw: tuple[int, int] | None = None) -> torch.Tensor:
    """Feature-map cell coordinates to image pixel coordinates (inverse of :func:`image_to_feature`)."""
    if align_corners:
        k = _cells_per_pixel(stride, map_hw, uv)
        return uv / torch.where(k > 0, k, torch.ones_like(k))
    return uv * stride + (stride - 1) / 2.0


def sample_at_pixels(fmap: torch.Tensor, xy: torch.Tensor, image_hw: tuple[int, int],
                     align_corners: bool = ALIGN_CORNERS, padding_mode: str = "border") -> torch.Tensor:
    """Bilinearly sample a feature map at image pixel coordinates.

    Args:
        fmap: ``(B, C, h, w)`` feature map covering an image of size ``image_hw`` (``h = H / stride``).
        xy: ``(B, N, 2)`` pixel coordinates in the image.
        image_hw: ``(H, W)`` of the image that ``xy`` refers to.
        align_corners, padding_mode: the pixel convention (module docstring): capslight's ``False`` with
            ``border`` padding, the authors' ``True`` with ``zeros``.

    Returns:
        ``(B, N, C)`` features. At a cell centre this is exactly the map value there.
    """
    if fmap.ndim != 4 or xy.ndim != 3 or xy.shape[-1] != 2:
        raise ValueError(
            f"fmap must be (B, C, h, w) and xy (B, N, 2); got fmap {tuple(fmap.shape)}, xy {tuple(xy.shape)}"
        )
    if fmap.shape[0] != xy.shape[0]:
        raise ValueError(f"batch sizes differ: fmap has {fmap.shape[0]}, xy has {xy.shape[0]}")
    # in the wider of the two dtypes: float32 queries on a float64 map are normalised in float64
    xy = xy.to(torch.promote_types(xy.dtype, fmap.dtype))
    grid = pixel_to_normalized(xy, image_hw, align_corners).to(fmap.dtype).unsqueeze(2)  # (B, N, 1, 2)
    out = F_nn.grid_sample(fmap, grid, mode="bilinear", padding_mode=padding_mode, align_corners=align_corners)
    return out.squeeze(3).transpose(1, 2)


def relative_pose(T_w2c0: _Pose, T_w2c1: _Pose) -> _Pose:
    """``T_0to1 = T_w2c1 @ inv(T_w2c0)`` for world-to-camera poses ``(..., 4, 4)`` (torch tensors or numpy arrays).

    ``T_0to1`` maps camera-0 coordinates to camera-1 coordinates; the result has the type of the inputs.
    """
    if isinstance(T_w2c0, np.ndarray) or isinstance(T_w2c1, np.ndarray):
        return np.asarray(T_w2c1) @ np.linalg.inv(np.asarray(T_w2c0))
    return T_w2c1 @ torch.linalg.inv(T_w2c0)


def _lookup_depth(depth: np.ndarray, b: np.ndarray, xy: np.ndarray, interpolation: str,
                  edge_rel_tol: float) -> np.ndarray:
    """Depth ``(M,)`` of maps ``depth (B, H, W)`` at points ``xy (M, 2)`` of maps ``b (M,)``; 0 outside/unknown."""
    _, h, w = depth.shape
    x, y = xy[:, 0], xy[:, 1]
    out = np.zeros(len(xy), np.float64)
    if interpolation == "nearest":
        xi, yi = np.round(x).astype(np.int64), np.round(y).astype(np.int64)
        inside = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
        out[inside] = depth[b[inside], yi[inside], xi[inside]]
    else:
        x0 = np.floor(x).astype(np.int64)
        y0 = np.floor(y).astype(np.int64)
        inside = (x0 >= 0) & (y0 >= 0) & (x0 + 1 < w) & (y0 + 1 < h)
        # Points in the outermost half pixel have no four neighbours: they use their nearest pixel.
        edge = ~inside & (x > -0.5) & (y > -0.5) & (x < w - 0.5) & (y < h - 0.5)
        if inside.any():
            bi, xi, yi = b[inside], x0[inside], y0[inside]
            fx, fy = x[inside] - xi, y[inside] - yi
            d = np.stack([depth[bi, yi, xi], depth[bi, yi, xi + 1], depth[bi, yi + 1, xi],
                          depth[bi, yi + 1, xi + 1]], -1).astype(np.float64)
            # Interpolating across a depth edge would invent a surface between fore- and background.
            ok = (d.min(-1) > 0) & (d.max(-1) <= d.min(-1) * (1 + edge_rel_tol))
            val = (d[:, 0] * (1 - fx) * (1 - fy) + d[:, 1] * fx * (1 - fy) + d[:, 2] * (1 - fx) * fy
                   + d[:, 3] * fx * fy)
            out[inside] = np.where(ok, val, 0.0)
        if edge.any():
            xi = np.clip(np.round(x[edge]).astype(np.int64), 0, w - 1)
            yi = np.clip(np.round(y[edge]).astype(np.int64), 0, h - 1)
            out[edge] = depth[b[edge], yi, xi]
    out[~np.isfinite(out)] = 0.0
    return out


def _check_interpolation(interpolation: str) -> None:
    if interpolation not in ("bilinear", "nearest"):
        raise ValueError(f"interpolation must be 'bilinear' or 'nearest'; got {interpolation!r}")


def sample_depth(depth: np.ndarray, xy: np.ndarray, interpolation: str = "bilinear",
                 edge_rel_tol: float = 0.05) -> np.ndarray:
    """Depth at sub-pixel points, 0 where unknown, outside the map or (bilinear) across a depth edge.

    Args:
        depth: ``(H, W)`` or ``(B, H, W)`` depth maps (0 = unknown).
        xy: ``(N, 2)`` or ``(B, N, 2)`` pixel coordinates (origin at the centre of the top-left pixel).
        interpolation: ``"bilinear"``: the four neighbours weighted by ``(1 - fx)(1 - fy)``, ``fx (1 - fy)``,
            ``(1 - fx) fy``, ``fx fy``, and 0 when one is unknown or they disagree by more than ``edge_rel_tol``
            (relative to the nearest); points in the outer half pixel take their nearest pixel.
            ``"nearest"``: the pixel whose centre is nearest.
        edge_rel_tol: the depth-edge tolerance of the bilinear lookup.

    Returns:
        float64 ``(N,)`` or ``(B, N)``.
    """
    _check_interpolation(interpolation)
    depth = np.asarray(depth)
    xy = np.asarray(xy, np.float64)
    if depth.ndim not in (2, 3) or xy.ndim != depth.ndim or xy.shape[-1] != 2 or (
            depth.ndim == 3 and depth.shape[0] != xy.shape[0]):
        raise ValueError(f"depth must be (H, W) with xy (N, 2), or (B, H, W) with xy (B, N, 2); got depth "
                         f"{depth.shape}, xy {xy.shape}")
    d3 = depth if depth.ndim == 3 else depth[None]
    p3 = xy if xy.ndim == 3 else xy[None]
    bidx = np.repeat(np.arange(d3.shape[0]), p3.shape[1])
    out = np.zeros(bidx.shape, np.float64)
    flat = p3.reshape(-1, 2)
    fin = np.isfinite(flat).all(1)
    out[fin] = _lookup_depth(d3, bidx[fin], flat[fin], interpolation, edge_rel_tol)
    return out.reshape(xy.shape[:-1])


def warp_depth(
    xy0: np.ndarray,
    depth0: np.ndarray,
    K0: np.ndarray,
    K1: np.ndarray,
    T_0to1: np.ndarray,
    depth1: np.ndarray | None = None,
    *,
    rel_tol: float,
    image1_hw: tuple[int, int] | None = None,
    interpolation: str = "bilinear",
    tol_relative_to: str = "warped",
    min_depth: float = 1e-9,
) -> tuple[np.ndarray, np.ndarray]:
    """Move points of image 0 into image 1 with depth: ``x1 ~ K1 (R z0 K0^-1 [x0, 1] + t)``.

    Args:
        xy0: ``(N, 2)`` or ``(B, N, 2)`` pixel coordinates in image 0.
        depth0: ``(H0, W0)`` or ``(B, H0, W0)`` depth of image 0, read at ``xy0`` with :func:`sample_depth`
            (``interpolation``, edge tolerance ``rel_tol``).
        K0, K1: ``(3, 3)`` or ``(B, 3, 3)`` intrinsics. T_0to1: ``(4, 4)`` or ``(B, 4, 4)`` (:func:`relative_pose`).
        depth1: optional ``(H1, W1)`` or ``(B, H1, W1)`` depth of image 1 for the occlusion test; its size is
            image 1's size (``image1_hw`` is needed without it).
        rel_tol: the occlusion tolerance: a point is occluded in view 1 unless ``|d1 - z1| <= rel_tol * ref`` where
            ``z1`` is its depth in camera 1, ``d1`` depth1 at its projection and ``ref = z1``
            (``tol_relative_to="warped"``) or ``ref = d1`` (``"observed"``). Also the bilinear edge tolerance.
        min_depth: points with ``z1 <= min_depth`` are behind (or on) camera 1.

    Returns:
        ``(xy1, valid)``: float64 ``(N, 2)`` / ``(B, N, 2)`` positions in image 1 (NaN where not valid) and bool
        ``(N,)`` / ``(B, N)``: depth0 known, in front of camera 1, inside ``[-0.5, W1-0.5] x [-0.5, H1-0.5]`` and,
        with ``depth1``, not occluded.
    """
    _check_interpolation(interpolation)
    if tol_relative_to not in ("warped", "observed"):
        raise ValueError(f"tol_relative_to must be 'warped' or 'observed'; got {tol_relative_to!r}")
    xy0 = np.asarray(xy0, np.float64)
    batched = xy0.ndim == 3
    K0, K1, T = (np.asarray(a, np.float64) for a in (K0, K1, T_0to1))
    for name, a, shape in (("K0", K0, (3, 3)), ("K1", K1, (3, 3)), ("T_0to1", T, (4, 4))):
        if a.shape[-2:] != shape or a.ndim != xy0.ndim or (
                batched and a.shape[0] != xy0.shape[0]):
            raise ValueError(f"{name} must be {'(B, ' if batched else '('}{shape[0]}, {shape[1]}) for xy0 "
                             f"{xy0.shape}; got {a.shape}")
    if depth1 is None and image1_hw is None:
        raise ValueError("warp_depth needs depth1 or image1_hw (the size of image 1)")
    z0 = sample_depth(depth0, xy0, interpolation, rel_tol)
    hom = np.concatenate([xy0, np.ones((*xy0.shape[:-1], 1))], -1)
    X0 = hom @ np.swapaxes(np.linalg.inv(K0), -1, -2) * z0[..., None]
    X1 = X0 @ np.swapaxes(T[..., :3, :3], -1, -2) + T[..., None, :3, 3] if batched else \
        X0 @ T[:3, :3].T + T[:3, 3]
    z1 = X1[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        x1 = X1 @ np.swapaxes(K1, -1, -2)
        x1 = x1[..., :2] / x1[..., 2:3]
    h, w = (np.asarray(depth1).shape[-2:] if depth1 is not None else image1_hw)
    valid = (z0 > 0) & (z1 > min_depth) & np.isfinite(x1).all(-1)
    valid &= (x1[..., 0] >= -0.5) & (x1[..., 0] <= w - 0.5) & (x1[..., 1] >= -0.5) & (x1[..., 1] <= h - 0.5)
    if depth1 is not None:
        d1 = np.zeros(valid.shape)
        if valid.any():
            d1[valid] = sample_depth(depth1, np.where(valid[..., None], x1, np.nan), interpolation,
                                     rel_tol)[valid]
        ref = np.abs(z1) if tol_relative_to == "warped" else np.maximum(d1, 1e-9)
        valid &= (d1 > 0) & (np.abs(d1 - z1) <= rel_tol * ref)
    return np.where(valid[..., None], x1, np.nan), valid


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


def point_line_distance(x1: torch.Tensor, lines: torch.Tensor, eps: float = 1e-12,
                        guard: str = "smooth") -> torch.Tensor:
    """Unsigned distance ``(B, N)`` in pixels of points ``x1 (B, N, 2)`` to lines ``(B, N, 3)`` (a x + b y + c = 0).

    ``guard``: ``smooth`` divides by ``sqrt(a^2 + b^2 + eps)``; ``reference`` (the authors') divides the line by
    ``max(sqrt(a^2 + b^2), 1e-8)`` first. Both keep a degenerate line (a = b = 0) finite.
    """
    if guard == "reference":
        unit = lines / torch.linalg.vector_norm(lines[..., :2], dim=-1, keepdim=True).clamp_min(1e-8)
        return (unit[..., 0] * x1[..., 0] + unit[..., 1] * x1[..., 1] + unit[..., 2]).abs()
    if guard != "smooth":
        raise ValueError(f"guard={guard!r} is not one of smooth|reference")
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
