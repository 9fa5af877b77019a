"""The test-time frame search's functional core (capslight.features.frames): the grid, the similarity warp and its
point map against OpenCV's resampling, and the choice of the best frame."""

from __future__ import annotations

import numpy as np
import pytest

from capslight.features.frames import (
    SELECT_RATIO,
    frame_grid,
    match_best_frame,
    similarity_matrix,
    similarity_warp,
    warp_points,
)
from capslight.features.nearest_neighbours import mutual_nn_match


def test_the_grid_puts_the_identity_first_and_drops_duplicates():
    g = frame_grid([90, 0], [1, 2])
    assert g.tolist() == [[0, 1], [90, 1], [90, 2], [0, 2]]
    assert frame_grid([0], [1]).tolist() == [[0, 1]]
    assert frame_grid(None, [2]).tolist() == [[0, 1], [0, 2]] and frame_grid([90], None).tolist() == [[0, 1], [90, 1]]


@pytest.mark.parametrize("rot, scales, culprit", [([], [1], "frame_rotations_deg"), ([0, 200], [1], r"=\[0, 200\]"),
                                                   ([0], [0], r"frame_scales=\[0\]"), ([0], [float("nan")], "scales"),
                                                   ([float("inf")], [1], "rotations")])
def test_a_bad_grid_is_named(rot, scales, culprit):
    with pytest.raises(ValueError, match=culprit):
        frame_grid(rot, scales, key="method")


def test_the_warp_of_a_quarter_turn_is_exact_and_the_points_follow_the_pixels():
    # analytic: a 90-degree turn (counter-clockwise on screen) of a 3 x 5 image is its np.rot90, on a 5 x 3 canvas
    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (3, 5, 3), dtype=np.uint8)
    out, m = similarity_warp(img, 90, 1.0)
    assert out.shape == (5, 3, 3)
    np.testing.assert_array_equal(out, np.rot90(img))
    # pixel (x, y) of the image lands on the pixel of the canvas that holds it; the centre stays the centre
    ys, xs = np.mgrid[0:3, 0:5]
    xy = np.c_[xs.ravel(), ys.ravel()].astype(np.float32)
    to = np.rint(warp_points(xy, m)).astype(int)
    np.testing.assert_array_equal(out[to[:, 1], to[:, 0]], img[ys.ravel(), xs.ravel()])
    np.testing.assert_allclose(warp_points(np.array([[2.0, 1.0]]), m), [[1.0, 2.0]], atol=1e-9)


def test_the_scaled_warp_keeps_a_bright_pixel_under_its_mapped_point_and_holds_the_whole_image():
    img = np.zeros((40, 60, 3), np.uint8)
    img[13, 37] = 255
    for angle, scale in ((0, 2.0), (30, 1.41), (-45, 0.71), (180, 1.0)):
        out, m = similarity_warp(img, angle, scale)
        p = warp_points(np.array([[37.0, 13.0]]), m)[0]
        y, x = np.unravel_index(out[..., 0].argmax(), out.shape[:2])
        assert abs(x - p[0]) <= 1 and abs(y - p[1]) <= 1, (angle, scale, (x, y), p)
        # the four corner pixels' centres lie on the canvas
        corners = warp_points(np.array([[0, 0], [59, 0], [0, 39], [59, 39]], np.float32), m)
        assert (corners >= -0.5).all() and (corners[:, 0] <= out.shape[1] - 0.5).all()
        assert (corners[:, 1] <= out.shape[0] - 0.5).all()
    _, (h, w) = similarity_matrix((40, 60), 0, 2.0)
    assert (h, w) == (80, 120)


def _unit(x):
    return (x / np.linalg.norm(x, axis=-1, keepdims=True)).astype(np.float32)


def test_the_frame_with_the_most_matches_wins_on_either_side_and_indexes_the_unwarped_keypoints():
    rng = np.random.default_rng(1)
    d0, d1 = _unit(rng.normal(size=(50, 16))), _unit(rng.normal(size=(40, 16)))
    perm = rng.permutation(50)[:40]
    frames1 = _unit(rng.normal(size=(40, 3, 16)))
    frames1[:, 0] = d1
    frames1[:, 2] = d0[perm]  # frame 2 of image 1 holds image 0's descriptors, shuffled
    m, at, counts = match_best_frame(d0, d1, mutual_nn_match, frames1=frames1)
    assert at == (0, 2) and counts[2] == 40 and counts.argmax() == 2 and len(counts) == 3  # 40 exact: ratio 0
    np.testing.assert_array_equal(perm[m.indices[:, 1]], m.indices[:, 0])
    # the same frame on image 0's side: frame 1 of image 0 holds image 1's descriptors
    frames0 = _unit(rng.normal(size=(50, 2, 16)))
    frames0[:, 0] = d0
    frames0[perm, 1] = d1
    m, at, counts = match_best_frame(d0, d1, mutual_nn_match, frames0=frames0, frames1=frames1[:, :2])
    assert at == (1, 0) and counts.tolist()[-1] == 40 and len(counts) == 3
    np.testing.assert_array_equal(perm[m.indices[:, 1]], m.indices[:, 0])
    # a loop over the candidates gives the same scores (batch against loop): the matches passing the ratio test
    def score(a, b):
        return int((mutual_nn_match(a, b).ratios < SELECT_RATIO).sum())

    assert counts.tolist() == [score(d0, frames1[:, k]) for k in range(2)] + [score(frames0[:, 1], d1)]
    # ties go to the earlier candidate: the two images as they are first
    m, at, _ = match_best_frame(d0, d0, mutual_nn_match, frames1=np.stack([d0, d0], 1).astype(np.float16))
    assert at == (0, 0) and len(m) == 50
    with pytest.raises(ValueError, match=r"frames1 must be \(N, F, D\)"):
        match_best_frame(d0, d1, mutual_nn_match, frames1=frames1[:, 0])
    with pytest.raises(ValueError, match="frames0"):
        match_best_frame(d0, d1, mutual_nn_match, frames0=frames1)


def test_a_candidate_scores_its_distinctive_matches_not_its_mutual_ones():
    # frame 1 has more mutual matches, all ambiguous (two near-equal neighbours each); frame 2 fewer, distinct ones
    rng = np.random.default_rng(2)
    d0 = _unit(rng.normal(size=(30, 32)))
    near = _unit(d0 + 0.05 * rng.normal(size=d0.shape))
    ambiguous = np.concatenate([near, _unit(d0 + 0.05 * rng.normal(size=d0.shape))])  # 60 rows: two per query
    distinct = np.concatenate([near[:20], _unit(rng.normal(size=(40, 32)))])
    frames1 = np.stack([_unit(rng.normal(size=(60, 32))), ambiguous, distinct], axis=1)
    m, at, scores = match_best_frame(d0, frames1[:, 0], mutual_nn_match, frames1=frames1)
    assert len(mutual_nn_match(d0, ambiguous)) > len(mutual_nn_match(d0, distinct))
    assert at == (0, 2) and scores[2] >= 20 > scores[1], scores  # the 20 near copies, maybe a chance one
    # the winner returns all its mutual matches, not only the distinctive ones
    assert len(m) == len(mutual_nn_match(d0, distinct))

