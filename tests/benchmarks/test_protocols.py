"""Evaluation protocols with hand-computed values, matching vs brute force / OpenCV, bad input and bad ground truth,
config validation, hloc export (the prediction cache: test_benchmarks_cache.py)."""

from __future__ import annotations

import cv2
import h5py
import numpy as np
import pytest
import torch

from capslight.benchmarks.datasets import load_sequence, read_homography, samples_from_folder
from capslight.benchmarks.estimators import estimate_homography, estimate_relative_pose
from capslight.benchmarks.hpatches import summarize_mma
from capslight.benchmarks.metrics import (
    corner_error,
    difficulty_of,
    image_corners,
    match_accuracy,
    pck_for_pair,
    pose_auc,
    rotation_error_deg,
    translation_error_deg,
    warp_points,
    warp_with_depth,
)
from capslight.features.descriptors import orb_describe
from capslight.features.export import names_to_pair, read_image_pairs, write_features, write_matches
from capslight.features.nearest_neighbours import mutual_nn_match
from capslight.image import read_image


def _rot(axis, deg):
    axis = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    return cv2.Rodrigues(axis * np.radians(deg))[0]


# ------------------------------------------------------------------------------------------------ matching
def test_mutual_nn_matches_brute_force_loop_and_chunking():
    g = torch.Generator().manual_seed(0)
    d0, d1 = torch.randn(300, 16, generator=g), torch.randn(250, 16, generator=g)
    m = mutual_nn_match(d0, d1, chunk_size=64)
    D = torch.cdist(d0.double(), d1.double())
    expected = [(i, int(D[i].argmin())) for i in range(300) if int(D[:, int(D[i].argmin())].argmin()) == i]
    assert [tuple(r) for r in m.indices.tolist()] == expected
    np.testing.assert_allclose(m.distances, [float(D[i, j]) for i, j in expected], rtol=1e-4)
    m_full = mutual_nn_match(d0, d1, chunk_size=10_000)
    np.testing.assert_array_equal(m.indices, m_full.indices)


def test_ratio_test_and_distance_threshold_by_hand():
    d0 = np.array([[0.0, 0.0], [10.0, 0.0]], np.float32)
    d1 = np.array([[1.0, 0.0], [3.0, 0.0], [10.0, 2.0]], np.float32)
    # NN of d0[0]: d1[0] at 1 (second 3 -> ratio 1/3); NN of d0[1]: d1[2] at 2 (second 7 -> ratio 2/7)
    m = mutual_nn_match(d0, d1)
    assert m.indices.tolist() == [[0, 0], [1, 2]]
    np.testing.assert_allclose(m.ratios, [1 / 3, 2 / 7], rtol=1e-5)
    assert mutual_nn_match(d0, d1, ratio=0.3).indices.tolist() == [[1, 2]]
    assert mutual_nn_match(d0, d1, max_distance=1.5).indices.tolist() == [[0, 0]]
    # score filter removes keypoint 0 of image 1 before matching: d0[0] then goes to d1[1] (mutual)
    m = mutual_nn_match(d0, d1, scores0=[1, 1], scores1=[0.1, 1, 1], min_score=0.5)
    assert m.indices.tolist() == [[0, 1], [1, 2]]


def test_hamming_matches_opencv_bruteforce():
    rng = np.random.default_rng(0)
    d0 = rng.integers(0, 256, (200, 32), dtype=np.uint8)
    d1 = np.concatenate([d0[:100] ^ (rng.random((100, 32)) < 0.02).astype(np.uint8), rng.integers(0, 256, (50, 32),
                                                                                                      dtype=np.uint8)])
    m = mutual_nn_match(d0, d1, chunk_size=37)
    bf = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True).match(d0, d1)
    ref = {(x.queryIdx, x.trainIdx): x.distance for x in bf}
    got = {tuple(r): d for r, d in zip(m.indices.tolist(), m.distances.tolist())}
    # identical except possibly where distances tie
    common = set(got) & set(ref)
    assert len(common) >= 0.95 * len(ref)
    for k in common:
        assert got[k] == ref[k]


def test_matching_rejects_bad_input():
    with pytest.raises(ValueError, match="dimensions differ"):
        mutual_nn_match(np.zeros((3, 4)), np.zeros((3, 5)))
    with pytest.raises(ValueError, match="non-finite"):
        mutual_nn_match(np.full((3, 4), np.nan), np.zeros((3, 4)))
    assert len(mutual_nn_match(np.zeros((0, 4)), np.zeros((3, 4)))) == 0


def test_orb_describe_keeps_every_point_in_order():
    img = (np.random.default_rng(0).random((80, 100, 3)) * 255).astype(np.uint8)
    xy = np.array([[0, 0], [99, 79], [50, 40], [5, 70]], np.float32)
    d = orb_describe(img, xy)
    assert d.shape == (4, 32) and d.dtype == np.uint8
    np.testing.assert_array_equal(orb_describe(img, xy[[2]]), d[[2]])


# ------------------------------------------------------------------------------------------------ MMA / PCK
def test_mma_counting_by_hand():
    H = np.array([[1, 0, 10], [0, 1, -5], [0, 0, 1]], np.float64)  # translation (10, -5)
    k0 = np.array([[0, 0], [10, 10], [20, 20], [30, 30]], np.float64)
    k1 = np.array([[10, -5], [21, 5], [30, 18], [50, 50]], np.float64)
    m = np.array([[0, 0], [1, 1], [2, 2], [3, 3]])
    # errors: 0, 1, 3, ~36.4
    acc = match_accuracy(k0, k1, m, H, [1, 2, 3, 10])
    np.testing.assert_allclose(acc, [0.5, 0.5, 0.75, 0.75])
    assert match_accuracy(k0, k1, np.zeros((0, 2), int), H, [1, 2]).tolist() == [0, 0]
    s = summarize_mma([{"split": "i", "accuracy": [1.0], "num_matches": 4},
                       {"split": "v", "accuracy": [0.0], "num_matches": 0},
                       {"split": "v", "accuracy": [0.5], "num_matches": 2}], [1.0], [10, 20])
    assert s["mma"]["overall"] == [0.5] and s["mma"]["v"] == [0.25] and s["mma"]["i"] == [1.0]
    assert s["num_matches"]["overall"] == 2.0 and s["num_features"] == 15.0


def test_warp_points_projective():
    H = np.array([[2, 0, 0], [0, 2, 0], [0, 0.01, 1]], np.float64)
    np.testing.assert_allclose(warp_points([[10, 100]], H), [[10.0, 100.0]])  # w = 2 -> (20, 200) / 2
    # on the line at infinity (w = 0) and next to it (|w| < 1e-12: finite but meaningless): inf
    out = warp_points([[10, -100], [10, -100 + 1e-11]], H)
    assert np.isinf(out).all()


def test_mma_uses_the_matched_pairs_of_both_images():
    H = np.array([[1, 0, 10], [0, 1, 0], [0, 0, 1]], np.float64)
    k0 = np.array([[0, 0], [5, 5]], np.float64)
    k1 = np.array([[15, 5], [10, 0], [99, 99]], np.float64)
    # k0[0] -> (10, 0) = k1[1]; k0[1] -> (15, 5) = k1[0]: crossed matches are right, straight ones wrong
    np.testing.assert_array_equal(match_accuracy(k0, k1, np.array([[0, 1], [1, 0]]), H, [0.5]), [1.0])
    np.testing.assert_array_equal(match_accuracy(k0, k1, np.array([[0, 0], [1, 1]]), H, [0.5]), [0.0])
    np.testing.assert_array_equal(match_accuracy(k0, k1, np.array([[1, 0], [0, 2]]), H, [0.5]), [0.5])


def test_pck_by_hand():
    gt = np.array([[0, 0], [0, 0], [0, 0]], np.float64)
    pred = np.array([[0, 0.5], [2, 0], [np.inf, 0]])
    np.testing.assert_allclose(pck_for_pair(pred, gt, [1, 2, 5]), [1 / 3, 2 / 3, 2 / 3])
    # away from the origin (a sum instead of the difference would be far off): errors 0.5, 2, 3 (on the thresholds)
    gt = np.array([[100, 50], [20, 30], [7, 7]], np.float64)
    pred = gt + np.array([[0.5, 0], [0, -2], [3, 0]])
    np.testing.assert_array_equal(pck_for_pair(pred, gt, [0.25, 2, 3]), [0, 2 / 3, 1])
    assert pck_for_pair(np.zeros((0, 2)), np.zeros((0, 2)), [1, 2]).tolist() == [0, 0]


# ------------------------------------------------------------------------------------------------ homography
def test_corner_error_by_hand():
    Hgt = np.eye(3)
    Hest = np.array([[1, 0, 3], [0, 1, 4], [0, 0, 1]], np.float64)  # every corner off by 5
    assert corner_error(Hest, Hgt, (100, 200)) == pytest.approx(5.0)
    Hs = np.diag([2.0, 1.0, 1.0])  # x doubles: corners x = 0, 199 -> errors 0, 199, 0, 199
    assert corner_error(Hs, Hgt, (100, 200)) == pytest.approx(99.5)
    assert corner_error(None, Hgt, (100, 200)) == float("inf")
    assert image_corners((100, 200)).tolist() == [[0, 0], [199, 0], [0, 99], [199, 99]]


@pytest.mark.parametrize("backend", ["opencv", "poselib"])
def test_homography_estimation_recovers_exact_h(backend):
    rng = np.random.default_rng(0)
    H = np.array([[0.9, 0.1, 20], [-0.05, 1.1, 5], [1e-4, 2e-4, 1]])
    x0 = rng.uniform(0, 300, (200, 2))
    x1 = warp_points(x0, H)
    x1[:40] += rng.uniform(-50, 50, (40, 2))  # 20 % outliers
    Hest, inl = estimate_homography(x0, x1, backend=backend, threshold_px=1.0)
    assert corner_error(Hest, H, (300, 300)) < 1e-3
    assert inl[40:].all() and inl[:40].sum() < 5


# ------------------------------------------------------------------------------------------------ pose
def test_angular_errors_by_hand():
    assert rotation_error_deg(np.eye(3), _rot([0, 0, 1], 30)) == pytest.approx(30.0)
    assert rotation_error_deg(_rot([1, 1, 0], 10), _rot([1, 1, 0], 25)) == pytest.approx(15.0)
    assert translation_error_deg([1, 0, 0], [1, 1, 0]) == pytest.approx(45.0)
    # the sign of t is unobservable from E: -t is as good as t
    assert translation_error_deg([1, 0, 0], [-1, 0, 0]) == pytest.approx(0.0)
    assert translation_error_deg([1, 0, 0], [-1, 0, 0], fold_sign=False) == pytest.approx(180.0)
    assert translation_error_deg([3, 0, 0], [0, 0, 1e-3]) == pytest.approx(90.0)  # scales do not matter
    assert translation_error_deg([1e-7, 0, 0], [0, 1e-7, 0]) == pytest.approx(90.0)
    # no baseline on either side: the direction is undefined, a failure (inf), never a NaN
    assert translation_error_deg([0, 0, 0], [1, 0, 0]) == float("inf")
    assert translation_error_deg([1, 0, 0], [0, 0, 0]) == float("inf")
    assert difficulty_of(10) == "easy" and difficulty_of(15) == "moderate" and difficulty_of(60) == "hard"
    assert difficulty_of(61) == "other"


def test_pose_errors_by_hand():
    from capslight.benchmarks.metrics import pose_errors

    T = np.eye(4)
    T[:3, :3], T[:3, 3] = _rot([0, 0, 1], 20), [2.0, 0, 0]
    # the estimate: 5 degrees more about the same axis, t rotated by 30 degrees in the x-y plane (any scale)
    eR, et = pose_errors(T, _rot([0, 0, 1], 25), 7 * np.array([np.cos(np.radians(30)), np.sin(np.radians(30)), 0]))
    assert (eR, et) == (pytest.approx(5.0), pytest.approx(30.0))
    assert pose_errors(T, np.eye(3), -T[:3, 3]) == (pytest.approx(20.0), pytest.approx(0.0))  # t up to sign
    assert pose_errors(T, None, None) == (float("inf"), float("inf"))
    assert pose_errors(T, np.eye(3), None) == (float("inf"), float("inf"))


def test_pose_auc_by_hand():
    # errors 0, 5 out of 2 pairs: recall 0 -> 1/2 at e=0 (jump), 1 at 5. AUC@10 = (0.5*5 + 0.25*5... ) by trapezoid:
    # points (0,0),(0,0.5),(5,1),(10,1): area = 0 + (0.5+1)/2*5 + 1*5 = 8.75 -> 0.875
    assert pose_auc([0.0, 5.0], [10.0]) == [pytest.approx(0.875)]
    # one failure (inf) of two, other error 0: recall 0.5 from 0 on -> 0.5
    assert pose_auc([0.0, np.inf], [5.0]) == [pytest.approx(0.5)]
    # a single error of 2.5 at threshold 5: (0,0),(2.5,1),(5,1) -> 1.25 + 2.5 = 3.75 / 5
    assert pose_auc([2.5], [5.0]) == [pytest.approx(0.75)]
    with pytest.raises(ValueError, match="NaN"):
        pose_auc([np.nan])


@pytest.mark.parametrize("backend", ["opencv", "poselib"])
def test_exact_matches_give_pose_auc_100(backend):
    rng = np.random.default_rng(1)
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    errs = []
    for k in range(4):
        R = _rot(rng.normal(size=3), 5 + 10 * k)
        t = rng.normal(size=3)
        X = np.concatenate([rng.uniform(-2, 2, (300, 2)), rng.uniform(4, 8, (300, 1))], 1)
        x0 = X @ K.T
        x0 = x0[:, :2] / x0[:, 2:]
        X1 = X @ R.T + t
        x1 = X1 @ K.T
        x1 = x1[:, :2] / x1[:, 2:]
        Rest, test, inl = estimate_relative_pose(x0, x1, K, K, backend=backend, image_sizes=((480, 640),) * 2)
        errs.append(max(rotation_error_deg(R, Rest), translation_error_deg(t, test)))
    auc = pose_auc(errs, (5.0, 10.0, 20.0))
    assert [100 * a for a in auc] == pytest.approx([100.0] * 3, abs=0.05)


def test_warp_with_depth_by_hand():
    K = np.array([[100.0, 0, 50], [0, 100, 50], [0, 0, 1]])
    depth0 = np.full((100, 100), 2.0, np.float32)
    depth0[0, 0] = 0  # unknown depth
    T = np.eye(4)
    T[0, 3] = 0.2  # camera 1 sees points shifted by +0.2 m in x: +10 px at depth 2
    xy0 = np.array([[50, 50], [0, 0], [95, 50]], np.float64)
    gt, valid = warp_with_depth(xy0, depth0, K, K, T, (100, 100))
    np.testing.assert_allclose(gt[0], [60, 50])
    assert valid.tolist() == [True, False, False]  # no depth; projects to x = 105, outside


def test_warp_with_depth_occlusion_and_nearest_depth_by_hand():
    K = np.array([[100.0, 0, 50], [0, 100, 50], [0, 0, 1]])
    T = np.eye(4)
    T[0, 3] = 0.2
    depth0 = np.full((100, 100), 2.0, np.float32)
    depth0[:, 31:] = 4.0  # a depth step between columns 30 and 31
    # x = 30.4 takes the nearest pixel's depth (2.0: lands at 30.4 + 10), not a bilinear mix (2.8) across the edge
    gt, valid = warp_with_depth(np.array([[30.4, 50.0]]), depth0, K, K, T, (100, 100))
    np.testing.assert_allclose(gt, [[40.4, 50.0]])
    assert valid.tolist() == [True]
    # occlusion against depth1 (z1 = 2 at x = 60), tolerance 0.1 relative to the observed depth1:
    # depth1 2.1: |0.1| <= 0.21 visible; 1.5: occluded; 1.81: |0.19| > 0.181 occluded (0.2 of z1 would pass)
    xy0 = np.array([[50.0, 50.0]])
    for d1, visible in ((2.1, True), (1.5, False), (1.81, False), (2.0, True)):
        depth1 = np.full((100, 100), d1, np.float32)
        gt, valid = warp_with_depth(xy0, np.full((100, 100), 2.0, np.float32), K, K, T, (100, 100), depth1)
        assert valid.tolist() == [visible], d1
        if visible:
            np.testing.assert_allclose(gt, [[60.0, 50.0]])
        else:
            assert np.isnan(gt).all()
    # a looser tolerance lets the 1.81 one through
    _, valid = warp_with_depth(xy0, np.full((100, 100), 2.0, np.float32), K, K, T, (100, 100),
                               np.full((100, 100), 1.81, np.float32), depth_tolerance=0.2)
    assert valid.tolist() == [True]


# ------------------------------------------------------------------------------------------------ bad input
def test_missing_h_file_is_named(tmp_path):
    seq = tmp_path / "v_test"
    seq.mkdir()
    img = np.zeros((20, 20, 3), np.uint8)
    for i in range(1, 7):
        cv2.imwrite(str(seq / f"{i}.ppm"), img)
    for k in range(2, 6):
        np.savetxt(seq / f"H_1_{k}", np.eye(3))
    with pytest.raises(ValueError, match="H_1_6"):
        load_sequence(seq)
    (seq / "H_1_6").write_text("1 0 0\n0 1 0 0\n0 0 1\n")
    with pytest.raises(ValueError, match=r"H_1_6:2: expected 3 values"):
        read_homography(seq / "H_1_6")


def test_unreadable_image_is_named(tmp_path):
    p = tmp_path / "broken.jpg"
    p.write_bytes(b"not a jpeg")
    with pytest.raises(ValueError, match="broken.jpg"):
        read_image(p)
    with pytest.raises(ValueError, match="not found"):
        read_image(tmp_path / "missing.png")


def test_pairs_line_with_wrong_field_count_is_named(tmp_path):
    scene = tmp_path / "scene"
    (scene / "images").mkdir(parents=True)
    (scene / "pairs_with_gt.txt").write_text("a.jpg b.jpg 0 0 1 2 3\n")
    with pytest.raises(ValueError, match=r"pairs_with_gt.txt:1: expected 38 fields"):
        samples_from_folder(scene)
    p = tmp_path / "pairs.txt"
    p.write_text("a.jpg b.jpg\nc.jpg\n")
    with pytest.raises(ValueError, match=r"pairs.txt:2: expected 2 fields"):
        read_image_pairs(p)


def test_self_pair_in_an_hloc_pairs_list_is_refused_naming_the_line(tmp_path):
    """COLMAP rejects an image matched with itself; the identity matches it would get must not be written."""
    p = tmp_path / "pairs.txt"
    p.write_text("# pairs\na.jpg b.jpg\nsub/c.jpg sub/c.jpg\n")
    with pytest.raises(ValueError, match=r"pairs.txt:3: self pair \(sub/c.jpg sub/c.jpg\).*COLMAP rejects"):
        read_image_pairs(p)


# ------------------------------------------------------------------------------------------------ export
def test_hloc_layout(tmp_path):
    assert names_to_pair("a/b.jpg", "c.jpg") == "a-b.jpg/c.jpg"
    assert names_to_pair("a/b.jpg", "c.jpg", "_") == "a-b.jpg_c.jpg"
    feats = {"keypoints": np.array([[1, 2], [3, 4], [5, 6]], np.float32), "descriptors": np.eye(3, 8, dtype=np.float32),
             "scores": np.ones(3, np.float32), "image_hw": np.array([40, 60])}
    write_features(tmp_path / "f.h5", "dir/x.jpg", feats)
    key = write_matches(tmp_path / "m.h5", "dir/x.jpg", "y.jpg", np.array([[0, 2], [2, 0]]), np.array([0.9, 0.5]), 3)
    with h5py.File(tmp_path / "f.h5") as f:
        g = f["dir/x.jpg"]
        assert g["descriptors"].shape == (8, 3) and g["keypoints"].shape == (3, 2)
        assert g["image_size"][()].tolist() == [60, 40]
    with h5py.File(tmp_path / "m.h5") as f:
        assert key == "dir-x.jpg/y.jpg"
        assert f[key]["matches0"][()].tolist() == [2, -1, 0]
        np.testing.assert_allclose(f[key]["matching_scores0"][()], [0.9, 0, 0.5])


# ------------------------------------------------------------------------------------------------ more hand cases
def test_mutual_check_by_hand():
    # both queries' nearest neighbour is d1[0]; d1[0]'s is d0[0]: only (0, 0) is mutual; d1[1] is nobody's NN
    d0 = np.array([[0.0], [1.0]], np.float32)
    d1 = np.array([[0.2], [5.0]], np.float32)
    assert mutual_nn_match(d0, d1).indices.tolist() == [[0, 0]]
    assert mutual_nn_match(d0, d1, mutual=False).indices.tolist() == [[0, 0], [1, 0]]
    # and from the other side: a set matched with itself is the identity
    d = np.random.default_rng(0).normal(size=(50, 8)).astype(np.float32)
    assert mutual_nn_match(d, d).indices.tolist() == [[i, i] for i in range(50)]


def test_mma_thresholds_are_inclusive_and_per_threshold():
    # a projective H with errors exactly on the thresholds: 2, 4 and 6 px (binary fractions: exact in float)
    H = np.diag([2.0, 2.0, 1.0])
    k0 = np.array([[1, 1], [2, 2], [3, 3], [4, 4]], np.float64)
    k1 = np.array([[4, 2], [4, 8], [6, 12], [8, 8]], np.float64)  # H k0 = (2,2),(4,4),(6,6),(8,8)
    m = np.array([[0, 0], [1, 1], [2, 2], [3, 3]])
    np.testing.assert_array_equal(match_accuracy(k0, k1, m, H, [0, 1.99, 2, 4, 6]), [0.25, 0.25, 0.5, 0.75, 1.0])
    # only the listed matches count: the correct pair (3, 3) alone
    np.testing.assert_array_equal(match_accuracy(k0, k1, m[[3]], H, [0.5]), [1.0])


def test_pose_auc_start_point_and_shape_by_hand():
    # all errors 0: recall is 1 from e=0 on, AUC 1 at every threshold (a curve not starting at (0, 0) still says 1)
    assert pose_auc([0.0, 0.0], [1.0, 10.0]) == [pytest.approx(1.0), pytest.approx(1.0)]
    # errors 1, 2, 3 at threshold 4: (0,0),(1,1/3),(2,2/3),(3,1),(4,1): 1/6 + 1/2 + 5/6 + 1 = 2.5 -> 0.625
    assert pose_auc([3.0, 1.0, 2.0], [4.0]) == [pytest.approx(0.625)]
    # a threshold below the smallest error: recall 0 up to it
    assert pose_auc([3.0, 1.0, 2.0], [0.5]) == [pytest.approx(0.0)]
    # errors 2 and 4 at threshold 3: (0,0),(2,1/2),(3,1/2): 0.5 + 0.5 = 1 -> 1/3 (SuperGlue's code leaves an error
    # equal to the threshold out: searchsorted's left side)
    assert pose_auc([2.0, 4.0], [3.0]) == [pytest.approx(1 / 3)]


def test_pose_summary_scores_the_worse_of_the_two_errors():
    from capslight.benchmarks.pose import summarize_pose

    # rotation right, translation 30 degrees off (and the other way round): a wrong pose at 5 and 10 degrees
    per_pair = [{"pair": "a", "err_R": 1.0, "err_t": 30.0, "num_matches": 10, "num_inliers": 8, "difficulty": "easy"},
                {"pair": "b", "err_R": 25.0, "err_t": 2.0, "num_matches": 10, "num_inliers": 8, "difficulty": "easy"}]
    g = summarize_pose(per_pair, (5.0, 10.0), (5.0, 10.0, 40.0))["groups"]["all"]
    assert g["acc_R"] == [0.5, 0.5] and g["acc_t"] == [0.5, 0.5]
    # AUC of max(err_R, err_t) = (30, 25): zero up to 10; at 40: (0,0),(25,.5),(30,1),(40,1) = 6.25+3.75+10 = 20/40
    assert g["auc"] == [0.0, 0.0, pytest.approx(0.5)]


# ------------------------------------------------------------------------------------------------ ground truth
def test_homography_singularity_test_is_scale_invariant(tmp_path):
    H = np.array([[0.9, 0.1, 20], [-0.05, 1.1, 5], [1e-4, 2e-4, 1]])
    p = tmp_path / "H_1_2"
    np.savetxt(p, H * 1e-5)  # the same homography at another scale (det 1e-15): valid
    np.testing.assert_allclose(read_homography(p), H * 1e-5)
    S = np.array([[1, 2, 3], [2, 4, 6 + 1e-12], [1, 1, 1]]) * 1e4  # rank 2 up to 1e-12, det ~1 at this scale
    np.savetxt(p, S)
    with pytest.raises(ValueError, match=r"H_1_2: homography is singular \(condition number"):
        read_homography(p)
    np.savetxt(p, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="H_1_2: homography is singular"):
        read_homography(p)


def _pairs_line(K0, K1, T, names=("a.png", "b.png")):
    return " ".join([*names, "0", "0"] + [repr(float(v)) for v in (*np.ravel(K0), *np.ravel(K1), *np.ravel(T))])


@pytest.mark.parametrize("case,match", [
    ("zero_focal", r"pairs_with_gt.txt:3: bad ground truth for pair \(a.png, b.png\): K1 has focal lengths fx=0"),
    ("non_orthonormal", r"pairs_with_gt.txt:3: .*rotation is not a rotation \(max \|R\^T R - I\| = 0.21"),
    ("reflection", r"pairs_with_gt.txt:3: .*rotation is not a rotation .*det = -1"),
    ("zero_translation", r"pairs_with_gt.txt:3: .*zero translation"),
])
def test_bad_pose_ground_truth_is_refused_naming_file_and_line(tmp_path, case, match):
    scene = tmp_path / "scene"
    (scene / "images").mkdir(parents=True)
    for n in ("a.png", "b.png"):
        cv2.imwrite(str(scene / "images" / n), np.zeros((48, 64, 3), np.uint8))
    K = np.array([[50.0, 0, 32], [0, 50, 24], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = _rot([0, 1, 0], 10), [1.0, 0, 0]
    K1, Tb = K.copy(), T.copy()
    if case == "zero_focal":
        K1[0, 0] = 0
    elif case == "non_orthonormal":
        Tb[:3, :3] = Tb[:3, :3] * 1.1  # scaled: ||R^T R - I|| = 0.21
    elif case == "reflection":
        Tb[:3, :3] = Tb[:3, :3] @ np.diag([1, 1, -1])
    else:
        Tb[:3, 3] = 0
    # line 1 a comment, line 2 a good pair (the other direction: a pair may appear once), line 3 the bad one
    good = _pairs_line(K, K, T, ("b.png", "a.png"))
    (scene / "pairs_with_gt.txt").write_text(f"# header\n{good}\n{_pairs_line(K, K1, Tb)}\n")
    with pytest.raises(ValueError, match=match):
        samples_from_folder(scene)
    (scene / "pairs_with_gt.txt").write_text(f"{_pairs_line(K, K, T)}\n")
    assert len(samples_from_folder(scene)) == 1


def test_a_repeated_pair_in_a_pose_pairs_file_is_refused_naming_both_lines(tmp_path):
    from capslight.benchmarks.datasets import pose_samples

    scene = tmp_path / "scene"
    (scene / "images").mkdir(parents=True)
    for n in ("a.png", "b.png", "c.png"):
        cv2.imwrite(str(scene / "images" / n), np.zeros((48, 64, 3), np.uint8))
    K = np.array([[50.0, 0, 32], [0, 50, 24], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = _rot([0, 1, 0], 10), [1.0, 0, 0]
    ab, ac = _pairs_line(K, K, T), _pairs_line(K, K, T, ("a.png", "c.png"))
    ba = _pairs_line(K, K, T, ("b.png", "a.png"))
    (scene / "pairs_with_gt.txt").write_text(f"# header\n{ab}\n{ac}\n\n{ab}\n")
    with pytest.raises(ValueError, match=r"pairs_with_gt.txt:5: pair \(a.png, b.png\) repeats line 2"):
        samples_from_folder(scene)
    with pytest.raises(ValueError, match=r"pairs_with_gt.txt:5: pair \(a.png, b.png\) repeats line 2"):
        pose_samples(tmp_path)  # a folder of scene folders
    (scene / "pairs_with_gt.txt").write_text(f"{ab}\n{ac}\n{ba}\n")  # the reverse direction is another pair
    assert len(samples_from_folder(scene)) == 3


def test_bad_pose_ground_truth_in_a_shard_is_refused(tmp_path, tiny_synth):
    import shutil

    from capslight.benchmarks.datasets import samples_from_shards

    src = sorted((tiny_synth / "test").glob("*.h5"))[0]
    shard = tmp_path / src.name
    shutil.copyfile(src, shard)
    assert len(samples_from_shards([shard])) > 0
    with h5py.File(shard, "a") as f:
        img1 = int(f["pairs/image1"][0])
        T = f["images/T_w2c"][()]
        T[img1] = T[int(f["pairs/image0"][0])]  # the second camera where the first is: no baseline
        del f["images/T_w2c"]
        f["images"].create_dataset("T_w2c", data=T)  # written without a checksum (the reader accepts v1 too)
    with pytest.raises(ValueError, match=rf"{shard.name}: bad ground truth for pair 0 .*zero translation"):
        samples_from_shards([shard])


# ------------------------------------------------------------------------------------------------ config
@pytest.mark.parametrize("override,key", [
    ("benchmark.max_sequences=0", "benchmark.max_sequences=0"),
    ("benchmark.max_keypoints=0", "benchmark.max_keypoints=0"),
    ("benchmark.max_keypoints=-5", "benchmark.max_keypoints=-5"),
    ("method.max_keypoints=0", "method.max_keypoints=0"),
])
def test_eval_config_refuses_empty_counts_naming_the_key(override, key, tmp_path):
    from hydra import compose, initialize_config_dir

    from capslight.benchmarks.cli import CONF_DIR
    from capslight.benchmarks.config import validate

    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=["benchmark=homography", f"benchmark.root={tmp_path}", "method=sift",
                                         override])
    with pytest.raises(ValueError, match=rf"{key} must be > 0"):
        validate(cfg)


def test_shared_data_tests_skip_naming_the_path(tmp_path):
    """Without ../shared/data the shared-data tests are skipped, and the skip says where the data was looked for."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parents[2]
    missing = tmp_path / "no_shared_data_here"
    r = subprocess.run([sys.executable, "-m", "pytest", "tests/benchmarks/test_shared.py", "-q", "-rs", "-p",
                        "no:cacheprovider", "-m", "not slow"], cwd=repo, capture_output=True, text=True, timeout=300,
                       env={**os.environ, "CAPSLIGHT_SHARED_DATA": str(missing)})
    assert r.returncode == 0, r.stdout[-2000:]
    assert f"shared data not found at {missing}" in r.stdout and "1 skipped" in r.stdout, r.stdout[-2000:]
