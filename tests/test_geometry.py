"""Pixel conventions and two-view geometry of capslight.geometry, against kornia / grid_sample / analytic values."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from kornia.geometry.epipolar import left_to_right_epipolar_distance, sampson_epipolar_distance

from capslight.geometry import (
    check_points_inside,
    epipolar_lines,
    feature_to_image,
    fundamental_from_pose,
    image_to_feature,
    normalized_to_pixel,
    pixel_to_normalized,
    point_line_distance,
    sample_at_pixels,
)


def _random_pose(b: int, gen: torch.Generator, dtype=torch.float64):
    """Random intrinsics (B, 3, 3) and relative poses (B, 4, 4) with a real baseline."""
    K = torch.zeros(b, 3, 3, dtype=dtype)
    K[:, 0, 0] = K[:, 1, 1] = 200 + 100 * torch.rand(b, generator=gen, dtype=dtype)
    K[:, 0, 2], K[:, 1, 2], K[:, 2, 2] = 160, 120, 1
    axis_angle = 0.3 * torch.randn(b, 3, generator=gen, dtype=dtype)
    from kornia.geometry.conversions import axis_angle_to_rotation_matrix

    T = torch.eye(4, dtype=dtype).repeat(b, 1, 1)
    T[:, :3, :3] = axis_angle_to_rotation_matrix(axis_angle)
    T[:, :3, 3] = torch.randn(b, 3, generator=gen, dtype=dtype)
    return K, T


def test_point_line_distance_matches_kornia_for_random_F():
    gen = torch.Generator().manual_seed(1)
    Fm = torch.randn(3, 3, 3, generator=gen, dtype=torch.float64)
    x0 = 300 * torch.rand(3, 50, 2, generator=gen, dtype=torch.float64)
    x1 = 300 * torch.rand(3, 50, 2, generator=gen, dtype=torch.float64)
    ours = point_line_distance(x1, epipolar_lines(Fm, x0))
    ref = left_to_right_epipolar_distance(x0, x1, Fm)
    torch.testing.assert_close(ours, ref, rtol=1e-9, atol=1e-9)


def test_point_on_epipolar_line_has_zero_distance_and_offset_is_metric():
    gen = torch.Generator().manual_seed(2)
    Fm = torch.randn(2, 3, 3, generator=gen, dtype=torch.float64)
    x0 = 300 * torch.rand(2, 20, 2, generator=gen, dtype=torch.float64)
    lines = epipolar_lines(Fm, x0)
    a, b, c = lines.unbind(-1)
    # A point on the line: the foot of the perpendicular from the origin, then moved along the normal by 7 px.
    n2 = a**2 + b**2
    on = torch.stack([-a * c / n2, -b * c / n2], -1)
    assert point_line_distance(on, lines).abs().max() < 1e-8
    normal = torch.stack([a, b], -1) / n2.sqrt()[..., None]
    torch.testing.assert_close(point_line_distance(on + 7.0 * normal, lines), torch.full_like(a, 7.0))


def test_fundamental_from_pose_satisfies_epipolar_constraint_for_projected_points():
    gen = torch.Generator().manual_seed(3)
    K, T = _random_pose(4, gen)
    X0 = torch.randn(4, 30, 3, generator=gen, dtype=torch.float64) + torch.tensor([0, 0, 6.0], dtype=torch.float64)
    X1 = X0 @ T[:, :3, :3].transpose(1, 2) + T[:, None, :3, 3]
    x0 = X0 @ K.transpose(1, 2)
    x1 = X1 @ K.transpose(1, 2)
    x0, x1 = x0[..., :2] / x0[..., 2:], x1[..., :2] / x1[..., 2:]
    Fm = fundamental_from_pose(K, K, T)
    assert point_line_distance(x1, epipolar_lines(Fm, x0)).max() < 1e-7
    assert sampson_epipolar_distance(x0, x1, Fm).max() < 1e-12
    # unit Frobenius norm, and a wrong match is far from its line
    torch.testing.assert_close(Fm.flatten(1).norm(dim=1), torch.ones(4, dtype=torch.float64))
    assert point_line_distance(x1.flip(1), epipolar_lines(Fm, x0)).mean() > 1.0


def test_fundamental_from_pose_rejects_non_finite_input():
    K, T = _random_pose(1, torch.Generator().manual_seed(0))
    T[0, 0, 3] = float("nan")
    with pytest.raises(ValueError, match="T_0to1"):
        fundamental_from_pose(K, K, T)


def test_pixel_normalized_round_trip_and_edges():
    xy = torch.tensor([[[-0.5, -0.5], [319.5, 239.5], [0.0, 0.0], [123.25, 77.5]]])
    uv = pixel_to_normalized(xy, (240, 320))
    torch.testing.assert_close(uv[0, 0], torch.tensor([-1.0, -1.0]))  # the image edge
    torch.testing.assert_close(uv[0, 1], torch.tensor([1.0, 1.0]))
    torch.testing.assert_close(uv[0, 2], torch.tensor([-1 + 1 / 320, -1 + 1 / 240]))  # a pixel centre
    torch.testing.assert_close(normalized_to_pixel(uv, (240, 320)), xy)


def test_grid_sample_at_pixel_coords_reads_the_pixel_and_interpolates_linearly():
    h, w = 6, 9
    ys, xs = torch.meshgrid(torch.arange(h, dtype=torch.float64), torch.arange(w, dtype=torch.float64),
                            indexing="ij")
    # channel 0 = x of each pixel centre, channel 1 = y: a linear map, so bilinear sampling must return the point.
    img = torch.stack([xs, ys])[None]
    pts = torch.tensor([[[0.0, 0.0], [3.0, 2.0], [2.25, 4.5], [7.9, 0.3]]], dtype=torch.float64)
    grid = pixel_to_normalized(pts, (h, w))[:, :, None]
    got = F.grid_sample(img, grid, mode="bilinear", align_corners=False).squeeze(-1).transpose(1, 2)
    torch.testing.assert_close(got, pts)
    torch.testing.assert_close(sample_at_pixels(img, pts, (h, w)), pts)


def test_descriptor_at_cell_centre_equals_map_value_on_every_level():
    gen = torch.Generator().manual_seed(4)
    H, W = 64, 96
    for stride in (1, 4, 16):
        fmap = torch.randn(2, 5, H // stride, W // stride, generator=gen, dtype=torch.float64)
        i = torch.randint(0, H // stride, (2, 7), generator=gen)
        j = torch.randint(0, W // stride, (2, 7), generator=gen)
        xy = feature_to_image(torch.stack([j, i], -1).double(), stride)
        got = sample_at_pixels(fmap, xy, (H, W))
        want = torch.stack([fmap[b, :, i[b], j[b]].T for b in range(2)])
        torch.testing.assert_close(got, want)


def test_feature_cell_centre_is_the_mean_of_its_pixels():
    # avg-pooling the pixel x-coordinates over s x s blocks gives the cell centre in image pixels
    H, W, s = 32, 48, 4
    xs = torch.arange(W, dtype=torch.float64).expand(1, 1, H, W)
    pooled = F.avg_pool2d(xs, s)[0, 0, 0]  # (W/s,)
    torch.testing.assert_close(pooled, feature_to_image(torch.arange(W // s, dtype=torch.float64), s))
    torch.testing.assert_close(image_to_feature(pooled, s), torch.arange(W // s, dtype=torch.float64))


def test_check_points_inside_names_the_argument():
    check_points_inside("query0", torch.tensor([[[-0.5, 0.0], [319.5, 239.5]]]), (240, 320))
    with pytest.raises(ValueError, match="query0"):
        check_points_inside("query0", torch.tensor([[[320.0, 0.0]]]), (240, 320))
    with pytest.raises(ValueError, match="xy"):
        check_points_inside("xy", torch.tensor([[[float("nan"), 0.0]]]), (240, 320))
