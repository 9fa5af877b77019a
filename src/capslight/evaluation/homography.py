"""Homography estimation accuracy on HPatches-layout sequences (SuperPoint's corner-correctness protocol).

SuperPoint (DeTone et al. 2018, Sec. 7.2), as used by CAPS Tab. 1: at most 1000 keypoints per image, mutual
nearest-neighbour matches, a robustly estimated homography; the four corners of image 1 (the centres of its
corner pixels) are warped by the estimated and by the true homography, and the estimate is correct at epsilon
when the *mean* corner distance is ``<= epsilon`` (SuperPoint's code uses ``<=``). No estimate = incorrect.
Accuracy at epsilon = 1, 3, 5 is the fraction of correct pairs.
"""

from __future__ import annotations

import numpy as np
from tqdm import tqdm

from capslight.evaluation.hpatches import group_by_split, list_sequences, load_sequence, split_of, warp_points
from capslight.evaluation.keypoints import read_image

__all__ = ["image_corners", "corner_error", "estimate_homography", "evaluate_homography", "RANSAC_BACKENDS"]

RANSAC_BACKENDS = ("opencv", "poselib")


def image_corners(image_hw: tuple[int, int]) -> np.ndarray:
    """``(4, 2)`` centres of the four corner pixels of an ``(H, W)`` image."""
    h, w = image_hw
    return np.array([[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1]], np.float64)


def corner_error(H_est: np.ndarray | None, H_gt: np.ndarray, image_hw: tuple[int, int]) -> float:
    """Mean distance (pixels of image 2) of the four corners of image 1 warped by ``H_est`` and ``H_gt``."""
    if H_est is None or not np.isfinite(H_est).all():
        return float("inf")
    c = image_corners(image_hw)
    d = np.linalg.norm(warp_points(c, H_est) - warp_points(c, H_gt), axis=1)
    return float(d.mean()) if np.isfinite(d).all() else float("inf")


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


def evaluate_homography(root, method, *, epsilons=(1.0, 3.0, 5.0), backend: str = "opencv",
                        threshold_px: float = 3.0, match_kwargs=None, cache=None, progress: bool = True,
                        max_sequences: int | None = None) -> dict:
    """Homography accuracy of ``method`` (its ``max_keypoints`` should be 1000 for the SuperPoint protocol).

    Returns ``epsilons``, ``accuracy`` {split: [E]} (overall/i/v/other), ``mean_corner_error`` (finite ones),
    ``num_pairs``, ``per_pair``.
    """
    from capslight.evaluation.cache import NullCache
    from capslight.evaluation.matching import mutual_nn_match

    cache = cache or NullCache()
    match_kwargs = dict(match_kwargs or {})
    seqs = [load_sequence(p) for p in list_sequences(root)][:max_sequences]
    per_pair = []
    for seq in tqdm(seqs, desc=f"homography/{method.name}", disable=not progress):
        img1 = None
        feats = []
        for i, p in enumerate(seq.image_paths):
            def compute(p=p):
                return method.extract(read_image(p))
            feats.append(cache.features(f"{seq.name}/{i + 1}", compute))
        img1 = read_image(seq.image_paths[0])
        for k in range(2, 7):
            f0, f1 = feats[0], feats[k - 1]
            m = cache.matches(f"{seq.name}/1_{k}", lambda f0=f0, f1=f1: mutual_nn_match(
                f0["descriptors"], f1["descriptors"], **match_kwargs).indices)
            H, inl = estimate_homography(f0["keypoints"][m[:, 0]], f1["keypoints"][m[:, 1]], backend=backend,
                                         threshold_px=threshold_px)
            err = corner_error(H, seq.homographies[k], img1.shape[:2])
            per_pair.append({"sequence": seq.name, "k": k, "split": split_of(seq.name), "corner_error": err,
                             "num_matches": int(len(m)), "num_inliers": int(inl.sum())})
    return summarize_homography(per_pair, epsilons)


def summarize_homography(per_pair: list[dict], epsilons) -> dict:
    out = {"epsilons": [float(e) for e in epsilons], "accuracy": {}, "num_pairs": {}, "mean_corner_error": {}}
    for g, sel in group_by_split(per_pair).items():
        errs = np.array([p["corner_error"] for p in sel], np.float64)
        out["accuracy"][g] = [float((errs <= e).mean()) if len(errs) else 0.0 for e in epsilons]
        out["num_pairs"][g] = len(sel)
        fin = errs[np.isfinite(errs)]
        out["mean_corner_error"][g] = float(fin.mean()) if len(fin) else float("inf")
    out["per_pair"] = per_pair
    return out
