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


# -- depth warp (the one warp of training ground truth, the shards evaluation and the synth overlap) ----------------
def test_relative_pose_numpy_and_torch_compose():
    import numpy as np

    from capslight.geometry import relative_pose

    gen = torch.Generator().manual_seed(4)
    _, T0 = _random_pose(3, gen)
    _, T1 = _random_pose(3, gen)
    T01 = relative_pose(T0, T1)
    torch.testing.assert_close(T01 @ T0, T1)  # X1 = T_0to1 X0 with X0 = T0 Xw
    np.testing.assert_allclose(relative_pose(T0.numpy(), T1.numpy()), T01.numpy(), atol=1e-12)
    assert isinstance(relative_pose(T0[0].numpy(), T1[0].numpy()), np.ndarray)


def test_sample_depth_bilinear_weights_by_hand():
    """A non-constant 2x2 map: swapping the x/y weights or two neighbours gives 2.125 instead of 2.375."""
    import numpy as np

    from capslight.geometry import sample_depth

    depth = np.array([[1.0, 2.0], [3.0, 5.0]])
    xy = np.array([[0.25, 0.5], [0.0, 0.0], [1.0, 0.0], [0.5, 0.75]])
    # (0.25, 0.5): 1*.75*.5 + 2*.25*.5 + 3*.75*.5 + 5*.25*.5; (0.5, 0.75): 1*.125 + 2*.125 + 3*.375 + 5*.375.
    expected = [2.375, 1.0, 2.0, 3.375]
    np.testing.assert_allclose(sample_depth(depth, xy, "bilinear", edge_rel_tol=10.0), expected, atol=1e-12)
    # With the default edge tolerance the four disagree (a depth edge): unknown rather than a blend.
    np.testing.assert_array_equal(sample_depth(depth, xy[:1]), [0.0])
    # Nearest: the pixel whose centre is nearest; outside the map or NaN input: 0.
    np.testing.assert_array_equal(sample_depth(depth, np.array([[0.4, 0.6], [2.0, 0.0], [np.nan, 0.0]]),
                                               "nearest"), [3.0, 0.0, 0.0])


def _ramp_scene():
    import numpy as np

    h, w, f, b = 40, 60, 50.0, 0.4
    K = np.array([[f, 0, 29.5], [0, f, 19.5], [0, 0, 1]])
    ys, xs = np.mgrid[0:h, 0:w]
    depth = (4.0 + 0.02 * xs + 0.05 * ys).astype(np.float64)  # bilinear interpolation of it is exact
    T = np.eye(4)
    T[0, 3] = -b  # camera 1 is b to the right of camera 0
    return h, w, f, b, K, depth, T


def test_warp_depth_analytic_with_non_constant_depth():
    """Sideways shift b over a depth ramp Z(x, y): the match is (x - f b / Z(x, y), y), Z at the sub-pixel point."""
    import numpy as np

    from capslight.geometry import warp_depth

    h, w, f, b, K, depth, T = _ramp_scene()
    xy = np.array([[30.3, 20.7], [10.25, 5.5], [1.0, 3.0], [55.6, 30.1], [12.9, 38.2]])
    Z = 4.0 + 0.02 * xy[:, 0] + 0.05 * xy[:, 1]
    x1, ok = warp_depth(xy, depth, K, K, T, rel_tol=0.05, image1_hw=(h, w))
    expected = np.stack([xy[:, 0] - f * b / Z, xy[:, 1]], 1)
    assert ok.tolist() == [True, True, False, True, True]  # x = 1 - ~4.9 leaves image 1
    np.testing.assert_allclose(x1[ok], expected[ok], atol=1e-9)
    assert np.isnan(x1[~ok]).all()


def test_warp_depth_occlusion_tolerance_reference_by_hand():
    """z1 = 1 and depth1 = 1.08 there: |d1 - z1| = 0.08 > 0.075 * z1 (occluded) but <= 0.075 * d1 = 0.081."""
    import numpy as np

    from capslight.geometry import warp_depth

    K = np.array([[10.0, 0, 4.5], [0, 10.0, 4.5], [0, 0, 1]])
    d0 = np.ones((10, 10))
    d1 = np.full((10, 10), 1.08)
    xy = np.array([[4.5, 4.5]])
    _, warped = warp_depth(xy, d0, K, K, np.eye(4), d1, rel_tol=0.075)
    _, observed = warp_depth(xy, d0, K, K, np.eye(4), d1, rel_tol=0.075, tol_relative_to="observed")
    _, loose = warp_depth(xy, d0, K, K, np.eye(4), d1, rel_tol=0.1)
    assert (warped.tolist(), observed.tolist(), loose.tolist()) == ([False], [True], [True])
    # Behind camera 1 (a half turn about y): never valid.
    T = np.diag([-1.0, 1.0, -1.0, 1.0])
    assert not warp_depth(xy, d0, K, K, T, rel_tol=0.1, image1_hw=(10, 10))[1].any()


def test_warp_depth_batch_equals_loop_and_kornia():
    """(B, N, 2) in one call equals B calls; the projection equals kornia's unproject / transform / project."""
    import numpy as np
    from kornia.geometry.camera.perspective import project_points, unproject_points
    from kornia.geometry.linalg import transform_points

    from capslight.geometry import sample_depth, warp_depth

    gen = torch.Generator().manual_seed(7)
    B, N, h, w = 3, 200, 48, 64
    K, T = _random_pose(B, gen)
    K[:, 0, 2], K[:, 1, 2] = (w - 1) / 2, (h - 1) / 2
    K[:, 0, 0] = K[:, 1, 1] = 60.0
    T[:, :3, 3] *= 0.2
    rng = np.random.default_rng(0)
    d0 = rng.uniform(4.0, 4.1, (B, h, w))
    d1 = rng.uniform(2.0, 8.0, (B, h, w))
    xy = rng.uniform(-0.5, [w - 0.5, h - 0.5], (B, N, 2))
    Kn, Tn = K.numpy(), T.numpy()
    x1, ok = warp_depth(xy, d0, Kn, Kn, Tn, d1, rel_tol=0.5)
    for i in range(B):
        xi, oi = warp_depth(xy[i], d0[i], Kn[i], Kn[i], Tn[i], d1[i], rel_tol=0.5)
        np.testing.assert_array_equal(oi, ok[i])
        np.testing.assert_allclose(xi, x1[i], rtol=0, atol=1e-9, equal_nan=True)
    assert 0 < ok.sum() < ok.size  # some inside and visible, some not
    z0 = torch.from_numpy(sample_depth(d0, xy, "bilinear", 0.5))
    X0 = unproject_points(torch.from_numpy(xy), z0[..., None], K[:, None])
    ref = project_points(transform_points(T, X0), K[:, None]).numpy()
    np.testing.assert_allclose(x1[ok], ref[ok], atol=1e-8)


def test_warp_depth_rejects_bad_arguments():
    import numpy as np

    from capslight.geometry import warp_depth

    K, d = np.eye(3), np.ones((4, 4))
    with pytest.raises(ValueError, match="depth1 or image1_hw"):
        warp_depth(np.zeros((2, 2)), d, K, K, np.eye(4), rel_tol=0.1)
    with pytest.raises(ValueError, match="T_0to1 must be"):
        warp_depth(np.zeros((2, 2)), d, K, K, np.eye(3), rel_tol=0.1, image1_hw=(4, 4))
    with pytest.raises(ValueError, match="interpolation"):
        warp_depth(np.zeros((2, 2)), d, K, K, np.eye(4), rel_tol=0.1, image1_hw=(4, 4), interpolation="cubic")
    with pytest.raises(ValueError, match="tol_relative_to"):
        warp_depth(np.zeros((2, 2)), d, K, K, np.eye(4), rel_tol=0.1, image1_hw=(4, 4), tol_relative_to="x")


def test_reference_pixel_convention_by_hand():
    """align_corners=True (the authors'): u = x / ((W - 1) / 2) - 1; cell j of w cells over W = w s pixels sits at
    j (W - 1) / (w - 1); sampling puts the corner cells on the corner pixels, zero outside."""
    from capslight.geometry import image_to_feature, normalized_to_pixel

    xy = torch.tensor([[0.0, 0.0], [63.0, 47.0], [31.5, 23.5], [-0.5, 10.0]], dtype=torch.float64)
    uv = pixel_to_normalized(xy, (48, 64), align_corners=True)
    want = torch.tensor([[-1.0, -1.0], [1.0, 1.0], [0.0, 0.0], [-1 - 1 / 63, 20 / 47 - 1]], dtype=torch.float64)
    torch.testing.assert_close(uv, want, rtol=0, atol=1e-15)
    torch.testing.assert_close(normalized_to_pixel(uv, (48, 64), align_corners=True), xy, rtol=0, atol=1e-13)
    # a 3x4 map of stride 16: cells at x = 0, 21, 42, 63 and y = 0, 23.5, 47
    cells = torch.tensor([[0.0, 0.0], [3.0, 2.0], [1.0, 1.0]], dtype=torch.float64)
    px = feature_to_image(cells, 16, align_corners=True, map_hw=(3, 4))
    torch.testing.assert_close(px, torch.tensor([[0.0, 0.0], [63.0, 47.0], [21.0, 23.5]], dtype=torch.float64))
    torch.testing.assert_close(image_to_feature(px, 16, align_corners=True, map_hw=(3, 4)), cells)
    with pytest.raises(ValueError, match="map_hw"):
        feature_to_image(cells, 16, align_corners=True)
    fmap = torch.arange(12.0, dtype=torch.float64).view(1, 1, 3, 4)
    got = sample_at_pixels(fmap, px[None], (48, 64), align_corners=True, padding_mode="zeros")[0, :, 0]
    torch.testing.assert_close(got, torch.tensor([0.0, 11.0, 5.0], dtype=torch.float64))
    # capslight's convention is unchanged: the default
    torch.testing.assert_close(pixel_to_normalized(xy[:1], (48, 64)), torch.tensor([[1 / 64 - 1, 1 / 48 - 1]],
                                                                                  dtype=torch.float64))


def test_point_line_distance_reference_guard():
    from capslight.geometry import point_line_distance

    lines = torch.tensor([[[3.0, 4.0, -5.0], [0.0, 0.0, 2.0], [3e-9, 4e-9, 0.0]]], dtype=torch.float64)
    x = torch.tensor([[[3.0, 4.0], [1.0, 1.0], [1.0, 1.0]]], dtype=torch.float64)
    ref = point_line_distance(x, lines, guard="reference")[0]
    # (3*3 + 4*4 - 5) / 5 = 4; a degenerate line: |c| / 1e-8; a tiny normal (norm 5e-9 < 1e-8): clamped too
    torch.testing.assert_close(ref, torch.tensor([4.0, 2e8, 7e-9 / 1e-8], dtype=torch.float64), rtol=1e-15, atol=0)
    smooth = point_line_distance(x, lines)[0]
    assert smooth[0] == pytest.approx(20 / (25 + 1e-12) ** 0.5, rel=1e-15) and smooth[1] == pytest.approx(2e6)
    with pytest.raises(ValueError, match="guard"):
        point_line_distance(x, lines, guard="nope")
