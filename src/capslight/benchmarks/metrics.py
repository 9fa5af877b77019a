"""Metrics shared by the benchmarks: homography warps and match accuracy (MMA), PCK, corner error, relative pose
errors and AUC, and the ground truth of a depth + pose pair.

Pose errors (UCN / SuperGlue): rotation error = angle of ``R_gt^T R``; translation error = angle between the
translation directions, folded as ``min(e, 180 - e)`` because an essential matrix fixes ``t`` only up to sign
(SuperGlue's ``compute_pose_error``); failed estimates get ``inf``. AUC (SuperGlue): of ``max(R error, t error)``,
the area under the recall-vs-error curve up to each threshold, normalised by it.
"""

from __future__ import annotations

import numpy as np

from capslight.geometry import warp_depth

__all__ = ["warp_points", "match_accuracy", "pck_for_pair", "image_corners", "corner_error", "rotation_error_deg",
           "translation_error_deg", "pose_errors", "pose_auc", "difficulty_of", "warp_with_depth", "DIFFICULTY"]

DIFFICULTY = (("easy", 0.0, 15.0), ("moderate", 15.0, 30.0), ("hard", 30.0, 60.0))


def warp_points(xy: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Apply ``H (3, 3)`` to ``xy (N, 2)`` -> ``(N, 2)``; points mapped to infinity become ``inf``."""
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    ph = np.concatenate([xy, np.ones((len(xy), 1))], 1) @ H.T
    w = ph[:, 2:3]
    with np.errstate(divide="ignore", invalid="ignore"):
        out = ph[:, :2] / w
    out[~np.isfinite(out).all(1) | (np.abs(w[:, 0]) < 1e-12)] = np.inf
    return out



def match_accuracy(kpts0: np.ndarray, kpts1: np.ndarray, matches: np.ndarray, H: np.ndarray,
                   thresholds) -> np.ndarray:
    """Fraction of correct matches ``(T,)`` at each threshold: ``|H x0 - x1| <= t``; 0 for no matches."""
    thresholds = np.asarray(thresholds, np.float64)
    if len(matches) == 0:
        return np.zeros(len(thresholds))
    err = np.linalg.norm(warp_points(kpts0[matches[:, 0]], H) - kpts1[matches[:, 1]], axis=1)
    return (err[:, None] <= thresholds[None]).mean(0)



def pck_for_pair(pred_xy: np.ndarray, gt_xy: np.ndarray, thresholds) -> np.ndarray:
    """Fraction ``(T,)`` of predictions within each threshold of the ground truth (``<=``); 0 for no queries."""
    thresholds = np.asarray(thresholds, np.float64)
    if len(gt_xy) == 0:
        return np.zeros(len(thresholds))
    err = np.linalg.norm(np.asarray(pred_xy, np.float64) - gt_xy, axis=1)
    return (err[:, None] <= thresholds[None]).mean(0)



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



def rotation_error_deg(R_gt: np.ndarray, R: np.ndarray) -> float:
    """Angle in degrees of the rotation ``R_gt^T R``."""
    cos = (np.trace(np.asarray(R_gt).T @ np.asarray(R)) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))



def translation_error_deg(t_gt: np.ndarray, t: np.ndarray, fold_sign: bool = True) -> float:
    """Angle in degrees between translation directions; ``fold_sign`` maps e to ``min(e, 180 - e)``."""
    t_gt, t = np.asarray(t_gt, np.float64).ravel(), np.asarray(t, np.float64).ravel()
    n_gt, n = np.linalg.norm(t_gt), np.linalg.norm(t)
    if n_gt < 1e-12 or n < 1e-12:
        # no baseline: the direction is undefined; count it as wrong rather than as a NaN
        return float("inf")
    e = float(np.degrees(np.arccos(np.clip((t_gt / n_gt) @ (t / n), -1.0, 1.0))))
    return min(e, 180.0 - e) if fold_sign else e



def pose_errors(T_gt: np.ndarray, R: np.ndarray | None, t: np.ndarray | None) -> tuple[float, float]:
    """``(R error, t error)`` in degrees of an estimate against ``T_gt (4, 4)``; ``(inf, inf)`` if ``R is None``."""
    if R is None or t is None:
        return float("inf"), float("inf")
    return rotation_error_deg(T_gt[:3, :3], R), translation_error_deg(T_gt[:3, 3], t)



def pose_auc(errors, thresholds=(5.0, 10.0, 20.0)) -> list[float]:
    """Area under the cumulative error curve up to each threshold, normalised to [0, 1] (SuperGlue).

    ``recall(e)`` = fraction of pairs with error <= e; the curve starts at (0, 0) and is integrated with the
    trapezoid rule up to the threshold (holding the recall constant after the last error below it).
    """
    errors = np.sort(np.asarray(errors, np.float64).ravel())
    if errors.size == 0:
        raise ValueError("pose_auc needs at least one error")
    if np.isnan(errors).any():
        raise ValueError("pose errors contain NaN (use inf for failures)")
    recall = np.arange(1, len(errors) + 1) / len(errors)
    errors = np.concatenate([[0.0], errors])
    recall = np.concatenate([[0.0], recall])
    aucs = []
    for t in thresholds:
        last = int(np.searchsorted(errors, t))
        e = np.concatenate([errors[:last], [t]])
        r = np.concatenate([recall[:last], [recall[last - 1]]])
        aucs.append(float(np.trapezoid(r, x=e) / t))
    return aucs



def difficulty_of(rotation_deg: float) -> str:
    for name, lo, hi in DIFFICULTY:
        if lo <= rotation_deg < hi or (name == "hard" and rotation_deg == hi):
            return name
    return "other"



def warp_with_depth(xy0: np.ndarray, depth0: np.ndarray, K0: np.ndarray, K1: np.ndarray, T_0to1: np.ndarray,
                    image1_hw: tuple[int, int], depth1: np.ndarray | None = None,
                    depth_tolerance: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Ground-truth positions ``(N, 2)`` in image 1 of ``xy0 (N, 2)`` and a validity mask ``(N,)``.

    Valid: depth0 > 0 at the point, in front of camera 1, inside image 1, and (with ``depth1``) the projected
    depth agrees with depth1 there within ``depth_tolerance`` (relative).
    """
    # capslight.geometry.warp_depth with this protocol's settings: nearest-pixel depth (bilinear would mix
    # foreground and background at edges) and the tolerance relative to the observed depth1.
    return warp_depth(np.asarray(xy0, np.float64).reshape(-1, 2), depth0, K0, K1, T_0to1, depth1,
                      rel_tol=depth_tolerance, image1_hw=image1_hw, interpolation="nearest",
                      tol_relative_to="observed")

