"""Test-time frame search: descriptors of an image under a grid of in-plane rotations and scale changes, and the
matching of a pair at the frames that match best.

Not the paper's: CAPS describes each image once, as it is, and its network (like every CNN descriptor trained on
upright photographs) is neither rotation- nor scale-invariant, so a pair rotated by 80 degrees with a 2.8x zoom
(HPatches ``v_boat``) fails where SIFT, which normalises each keypoint's orientation and scale, does not. The
search asks nothing of the network: each image is also warped by every similarity of the grid (rotation about the
image centre, then a uniform scale, onto a canvas that holds all of it), its keypoints are mapped by the same warp
and described there; a pair is matched with image 0 as it is against every frame of image 1 and with every frame
of image 0 against image 1 as it is, and the candidate with the most distinctive matches wins (ties: the earlier,
the two images as they are first): the mutual matches that also pass Lowe's ratio test at :data:`SELECT_RATIO`.
A wrong frame still gives about as many mutual nearest neighbours as the
right one on an upright pair, but few of them stand out from the second-nearest descriptor (the plain match
count picks wrong frames on upright synth pairs and loses MMA there: docs/results/frame-search.md). The
winner's matches are all its mutual matches (the protocols' mutual NN, not filtered by the ratio), indexing the
unwarped keypoints, so every benchmark scores them as usual.

Pixel convention (``capslight.image``): the origin is the centre of the top-left pixel, so an image of width ``w``
has its centre at ``x = (w - 1) / 2``; OpenCV's ``warpAffine`` maps pixel centres to pixel centres in the same
convention. Angles are OpenCV's: positive turns the displayed image counter-clockwise.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import cv2
import numpy as np

from capslight.features.nearest_neighbours import Matches

__all__ = ["frame_grid", "similarity_matrix", "similarity_warp", "warp_points", "match_best_frame",
           "FRAME_DESCRIPTORS", "SELECT_RATIO"]

# The features-dict key of the frame descriptors, ``(N, F, D)`` float16: keypoint-major, so that code which subsets
# the per-keypoint rows of a features dict (first dimension N) keeps them aligned; float16 because F copies of an
# image's descriptors are F times the cache space (unit-norm descriptors lose ~1e-3 of a distance).
FRAME_DESCRIPTORS = "frame_descriptors"
# A candidate's score: its mutual matches with a first-to-second nearest-neighbour distance ratio below this
# (Lowe's 0.8).
SELECT_RATIO = 0.8


def frame_grid(rotations_deg: Sequence[float] | None, scales: Sequence[float] | None,
               key: str = "method") -> np.ndarray:
    """The frames ``(F, 2)`` float64 of (rotation in degrees, scale): every rotation with every scale, the identity
    ``(0, 1)`` first, then the grid in the given order, duplicates dropped; ``None`` is ``[0]`` / ``[1]`` (no
    rotation / no scale change). ``ValueError`` naming ``<key>.frame_rotations_deg`` / ``<key>.frame_scales`` for
    an empty list, a non-finite value, a rotation outside [-180, 180] or a scale outside [1/8, 8]."""
    rotations_deg = [0.0] if rotations_deg is None else rotations_deg
    scales = [1.0] if scales is None else scales
    rot, sc = [float(a) for a in rotations_deg], [float(s) for s in scales]
    errors = []
    if not rot or any(not math.isfinite(a) or abs(a) > 180 for a in rot):
        errors.append(f"{key}.frame_rotations_deg={list(rotations_deg)} must be a non-empty list of angles in "
                      f"[-180, 180] degrees")
    if not sc or any(not math.isfinite(s) or not 1 / 8 <= s <= 8 for s in sc):
        errors.append(f"{key}.frame_scales={list(scales)} must be a non-empty list of scales in [0.125, 8]")
    if errors:
        raise ValueError("; ".join(errors))
    frames = [(0.0, 1.0)]
    for a in rot:
        for s in sc:
            if (a, s) not in frames:
                frames.append((a, s))
    return np.array(frames, np.float64)


def similarity_matrix(hw: tuple[int, int], angle_deg: float, scale: float) -> tuple[np.ndarray, tuple[int, int]]:
    """The ``(2, 3)`` affine map of the rotation by ``angle_deg`` about the centre of an image of size ``hw``
    followed by the scale ``scale``, translated so that the warped image fills a canvas ``(H, W)`` with its centre
    at the canvas centre; returns the matrix and the canvas size."""
    h, w = hw
    c = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    m = cv2.getRotationMatrix2D((float(c[0]), float(c[1])), float(angle_deg), float(scale))
    # the extent of the warped image: its corners' span (pixel edges at -0.5 and w - 0.5)
    corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]]) @ m[:, :2].T
    span = corners.max(0) - corners.min(0)
    W, H = max(1, int(math.ceil(span[0] - 1e-6))), max(1, int(math.ceil(span[1] - 1e-6)))
    m[:, 2] = np.array([(W - 1) / 2.0, (H - 1) / 2.0]) - m[:, :2] @ c
    return m, (H, W)


def similarity_warp(image: np.ndarray, angle_deg: float, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """``image (H, W, 3)`` warped by :func:`similarity_matrix` (bilinear, with no low-pass before a shrink; the
    canvas outside it black); returns the warped image and its ``(2, 3)`` matrix (apply it to points with
    :func:`warp_points`)."""
    m, (H, W) = similarity_matrix(image.shape[:2], angle_deg, scale)
    out = cv2.warpAffine(image, m, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return out, m


def warp_points(xy: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Points ``(N, 2)`` mapped by the affine ``m (2, 3)``; float32."""
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    return (xy @ m[:, :2].T + m[:, 2]).astype(np.float32)


def match_best_frame(desc0: np.ndarray, desc1: np.ndarray, match: Callable[[np.ndarray, np.ndarray], Matches],
                     frames0: np.ndarray | None = None, frames1: np.ndarray | None = None
                     ) -> tuple[Matches, tuple[int, int], np.ndarray]:
    """Match a pair at the frames that give the most distinctive matches (the first of equals).

    The candidates: image 0 as it is (``desc0 (N0, D)``) against every frame of image 1 (``frames1 (N1, F1, D)``,
    frame 0 matched at the full precision of ``desc1 (N1, D)``), then every other frame of image 0 (``frames0
    (N0, F0, D)``) against image 1 as it is. Warping either side covers the relative rotation and scale, so a grid
    of shrinking scales alone (cheaper to describe) serves zoom in both directions. ``match(d0, d1) -> Matches``.
    Without frames (both None) the one candidate is the two images as they are, ``match(desc0, desc1)`` of the
    arrays as given (binary descriptors keep their Hamming matching): the matchers call this with or without the
    search.

    A candidate's score is the number of its matches with ``ratios`` below :data:`SELECT_RATIO`. Returns the
    winning matches (all of them, indices into the unwarped keypoints), its ``(frame of image 0, frame of image
    1)`` and the score of every candidate in the order above ``(F1 + F0 - 1,)``.
    """
    d0, d1 = np.asarray(desc0), np.asarray(desc1)
    for name, fr, d in (("frames0", frames0, d0), ("frames1", frames1, d1)):
        if fr is not None and (np.ndim(fr) != 3 or np.shape(fr)[0] != d.shape[0] or np.shape(fr)[2] != d.shape[1]):
            raise ValueError(f"{name} must be (N, F, D) with the N x D of its image's descriptors {d.shape}; got "
                             f"{np.shape(fr)}")
    candidates = [(0, 0)]
    candidates += [(0, f) for f in range(1, 0 if frames1 is None else np.shape(frames1)[1])]
    candidates += [(f, 0) for f in range(1, 0 if frames0 is None else np.shape(frames0)[1])]

    def side(desc, frames, f):
        return desc if f == 0 else np.ascontiguousarray(frames[:, f], np.float32)

    best, best_i, scores = None, 0, np.zeros(len(candidates), np.int64)
    for i, (f0, f1) in enumerate(candidates):
        m = match(side(d0, frames0, f0), side(d1, frames1, f1))
        scores[i] = int((np.asarray(m.ratios) < SELECT_RATIO).sum())
        if best is None or scores[i] > scores[best_i]:
            best, best_i = m, i
    return best, candidates[best_i], scores
