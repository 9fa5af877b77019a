"""Robust estimators of the benchmarks: homographies and relative poses by RANSAC (OpenCV or poselib)."""

from __future__ import annotations

import numpy as np

__all__ = ["estimate_homography", "estimate_relative_pose", "RANSAC_BACKENDS"]

RANSAC_BACKENDS = ("opencv", "poselib")


def estimate_homography(xy0: np.ndarray, xy1: np.ndarray, *, backend: str = "opencv",
                        threshold_px: float = 3.0, seed: int = 0) -> tuple[np.ndarray | None, np.ndarray]:
    """Robust homography ``x1 ~ H x0`` from matched points ``(M, 2)``; ``(None, no inliers)`` when impossible.

    ``opencv``: ``cv2.findHomography(RANSAC)``; ``poselib``: LO-RANSAC + refinement. The threshold is the
    reprojection error in pixels of image 1 (OpenCV's default, 3 px, is what SuperPoint used).
    """
    if backend not in RANSAC_BACKENDS:
        raise ValueError(f"ransac backend={backend!r} is not one of {RANSAC_BACKENDS}")
    m = len(xy0)
    if m < 4:
        return None, np.zeros(m, bool)
    xy0 = np.asarray(xy0, np.float64)
    xy1 = np.asarray(xy1, np.float64)
    if backend == "opencv":
        import cv2

        cv2.setRNGSeed(seed)
        H, mask = cv2.findHomography(xy0, xy1, cv2.RANSAC, threshold_px, maxIters=10000, confidence=0.9999)
        if H is None:
            return None, np.zeros(m, bool)
        return H, mask.ravel().astype(bool)
    import poselib

    H, info = poselib.estimate_homography(xy0, xy1, {"max_reproj_error": threshold_px, "seed": seed}, {})
    inl = np.asarray(info.get("inliers", np.zeros(m, bool)), bool)
    if not inl.any():
        return None, inl
    return np.asarray(H), inl



def estimate_relative_pose(xy0: np.ndarray, xy1: np.ndarray, K0: np.ndarray, K1: np.ndarray, *,
                           backend: str = "opencv", threshold_px: float = 1.0, confidence: float = 0.99999,
                           image_sizes: tuple[tuple[int, int], tuple[int, int]] | None = None, seed: int = 0):
    """Relative pose ``(R (3, 3), t (3,), inliers (M,) bool)`` with ``X1 = R X0 + t``, or ``None`` (< 5 matches
    or no model). ``image_sizes`` = ``((H0, W0), (H1, W1))`` (poselib's camera model wants them).

    ``seed`` reaches poselib's RANSAC. OpenCV's ``findEssentialMat`` draws its samples from a generator of its own
    with a fixed seed, so its result is already deterministic and ``cv2.setRNGSeed`` does not change it (seeds 0-19
    gave the same poses on the 100 synth test pairs of two methods).
    """
    if backend not in RANSAC_BACKENDS:
        raise ValueError(f"ransac backend={backend!r} is not one of {RANSAC_BACKENDS}")
    xy0 = np.asarray(xy0, np.float64).reshape(-1, 2)
    xy1 = np.asarray(xy1, np.float64).reshape(-1, 2)
    if len(xy0) < 5:
        return None
    if backend == "opencv":
        import cv2

        cv2.setRNGSeed(seed)
        n0 = (xy0 - K0[[0, 1], [2, 2]][None]) / K0[[0, 1], [0, 1]][None]
        n1 = (xy1 - K1[[0, 1], [2, 2]][None]) / K1[[0, 1], [0, 1]][None]
        thr = threshold_px / np.mean([K0[0, 0], K0[1, 1], K1[0, 0], K1[1, 1]])
        E, mask = cv2.findEssentialMat(n0, n1, np.eye(3), threshold=thr, prob=confidence, method=cv2.RANSAC)
        if E is None:
            return None
        best = None
        # findEssentialMat may return several stacked 3x3 solutions: keep the one with most cheirality inliers.
        for Ei in np.split(E, len(E) // 3):
            n, R, t, m = cv2.recoverPose(Ei, n0, n1, np.eye(3), 1e9, mask=mask.copy())
            if best is None or n > best[0]:
                best = (n, R, t.ravel(), m.ravel() > 0)
        return best[1], best[2], best[3]
    import poselib

    (h0, w0), (h1, w1) = image_sizes if image_sizes is not None else ((0, 0), (0, 0))
    cams = [{"model": "PINHOLE", "width": int(w), "height": int(h), "params": [K[0, 0], K[1, 1], K[0, 2], K[1, 2]]}
            for K, (h, w) in ((K0, (h0, w0)), (K1, (h1, w1)))]
    pose, info = poselib.estimate_relative_pose(xy0, xy1, cams[0], cams[1],
                                                {"max_epipolar_error": threshold_px, "seed": seed}, {})
    inl = np.asarray(info.get("inliers", []), bool)
    if inl.sum() < 5:
        return None
    return np.asarray(pose.R), np.asarray(pose.t).ravel(), inl

