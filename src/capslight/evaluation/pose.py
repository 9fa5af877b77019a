"""Relative pose estimation benchmark.

* Errors (UCN / SuperGlue): rotation error = angle of ``R_gt^T R``; translation error = angle between the
  translation directions, folded as ``min(e, 180 - e)`` because an essential matrix fixes ``t`` only up to sign
  (SuperGlue's ``compute_pose_error``). Failed estimates get ``inf``.
* Accuracy (CAPS Tab. 2): fraction of pairs with rotation error < t and, separately, translation error < t, at
  5 and 10 degrees; pairs split by the ground-truth relative rotation into easy [0, 15), moderate [15, 30),
  hard [30, 60] degrees (larger rotations are reported as ``other``).
* AUC (SuperGlue): of ``max(R error, t error)``, the area under the recall-vs-error curve up to 5/10/20 degrees,
  normalised by the threshold.
* Estimation: essential matrix by RANSAC from mutual-NN matches, OpenCV (``findEssentialMat`` on calibrated
  points + ``recoverPose``, as SuperGlue's ``estimate_pose``) or poselib (``estimate_relative_pose``); the
  inlier threshold is given in pixels (converted for OpenCV by the mean focal length, as SuperGlue does).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from capslight.evaluation.keypoints import read_image

__all__ = [
    "rotation_error_deg", "translation_error_deg", "pose_errors", "pose_auc", "estimate_relative_pose",
    "PoseSample", "samples_from_folder", "samples_from_shards", "pose_samples", "evaluate_pose",
    "summarize_pose", "difficulty_of", "RANSAC_BACKENDS",
]

RANSAC_BACKENDS = ("opencv", "poselib")
DIFFICULTY = (("easy", 0.0, 15.0), ("moderate", 15.0, 30.0), ("hard", 30.0, 60.0))


def rotation_error_deg(R_gt: np.ndarray, R: np.ndarray) -> float:
    """Angle in degrees of the rotation ``R_gt^T R``."""
    cos = (np.trace(np.asarray(R_gt).T @ np.asarray(R)) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def translation_error_deg(t_gt: np.ndarray, t: np.ndarray, fold_sign: bool = True) -> float:
    """Angle in degrees between translation directions; ``fold_sign`` maps e to ``min(e, 180 - e)``."""
    t_gt, t = np.asarray(t_gt, np.float64).ravel(), np.asarray(t, np.float64).ravel()
    n = np.linalg.norm(t_gt) * np.linalg.norm(t)
    if n < 1e-12:
        # no baseline: the direction is undefined; count it as wrong rather than as a NaN
        return float("inf") if np.linalg.norm(t) < 1e-12 or np.linalg.norm(t_gt) < 1e-12 else 0.0
    e = float(np.degrees(np.arccos(np.clip(t_gt @ t / n, -1.0, 1.0))))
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


def estimate_relative_pose(xy0: np.ndarray, xy1: np.ndarray, K0: np.ndarray, K1: np.ndarray, *,
                           backend: str = "opencv", threshold_px: float = 1.0, confidence: float = 0.99999,
                           image_sizes: tuple[tuple[int, int], tuple[int, int]] | None = None, seed: int = 0):
    """Relative pose ``(R (3, 3), t (3,), inliers (M,) bool)`` with ``X1 = R X0 + t``, or ``None`` (< 5 matches
    or no model). ``image_sizes`` = ``((H0, W0), (H1, W1))`` (poselib's camera model wants them)."""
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


@dataclass
class PoseSample:
    """One pair with ground truth; images are loaded lazily by ``load0`` / ``load1``."""

    key: str  # unique id, also the cache key of the pair
    name0: str  # cache keys of the images
    name1: str
    load0: Callable[[], np.ndarray]
    load1: Callable[[], np.ndarray]
    K0: np.ndarray
    K1: np.ndarray
    T_0to1: np.ndarray


def _rot_deg(T: np.ndarray) -> float:
    return rotation_error_deg(np.eye(3), T[:3, :3])


def difficulty_of(rotation_deg: float) -> str:
    for name, lo, hi in DIFFICULTY:
        if lo <= rotation_deg < hi or (name == "hard" and rotation_deg == hi):
            return name
    return "other"


def samples_from_folder(scene_dir: str | Path) -> list[PoseSample]:
    """A folder with ``pairs_with_gt.txt`` (SuperGlue format) and ``images/``; rot != 0 is not supported."""
    from capslight.data.pairs_file import read_pairs_file

    scene_dir = Path(scene_dir)
    pairs_path = scene_dir / "pairs_with_gt.txt"
    records = read_pairs_file(pairs_path)
    img_dir = scene_dir / "images" if (scene_dir / "images").is_dir() else scene_dir
    out = []
    for i, r in enumerate(records):
        if r.rot0 or r.rot1:
            raise ValueError(f"{pairs_path}: pair {i} has an EXIF rotation ({r.rot0}, {r.rot1}); not supported")
        for n in (r.name0, r.name1):
            if not (img_dir / n).is_file():
                raise ValueError(f"{pairs_path}: pair {i} names {n!r}, which is not in {img_dir}")
        out.append(PoseSample(
            key=f"{scene_dir.name}/{r.name0}_{r.name1}".replace(".", "-"),
            name0=f"{scene_dir.name}/{r.name0}", name1=f"{scene_dir.name}/{r.name1}",
            load0=lambda p=img_dir / r.name0: read_image(p), load1=lambda p=img_dir / r.name1: read_image(p),
            K0=r.K0, K1=r.K1, T_0to1=r.T_0to1))
    return out


def samples_from_shards(shard_paths, max_pairs: int | None = None) -> list[PoseSample]:
    """Pairs of capslight shards (``K``, ``T_w2c`` of each image)."""
    from capslight.data.shards import ShardReader

    out = []
    for sp in shard_paths:
        r = ShardReader(sp)
        stem = Path(sp).stem
        for i in range(len(r)):
            p = r.pair(i)
            c0, c1 = r.camera(p["image0"]), r.camera(p["image1"])
            out.append(PoseSample(
                key=f"{stem}/{i}", name0=f"{stem}/img{p['image0']}", name1=f"{stem}/img{p['image1']}",
                load0=lambda r=r, j=p["image0"]: r.image(j), load1=lambda r=r, j=p["image1"]: r.image(j),
                K0=c0["K"], K1=c1["K"], T_0to1=c1["T_w2c"] @ np.linalg.inv(c0["T_w2c"])))
            if max_pairs is not None and len(out) >= max_pairs:
                return out
    return out


def pose_samples(root: str | Path, max_pairs: int | None = None) -> list[PoseSample]:
    """Samples from a scene folder, a folder of scene folders, a shard file, or a folder of ``*.h5`` shards."""
    root = Path(root)
    if root.is_file() and root.suffix == ".h5":
        return samples_from_shards([root], max_pairs)
    if not root.is_dir():
        raise ValueError(f"benchmark.root is neither a folder nor a .h5 shard: {root}")
    if (root / "pairs_with_gt.txt").is_file():
        s = samples_from_folder(root)
    else:
        scenes = sorted(p for p in root.iterdir() if (p / "pairs_with_gt.txt").is_file())
        shards = sorted(root.glob("*.h5"))
        if scenes:
            s = [x for d in scenes for x in samples_from_folder(d)]
        elif shards:
            return samples_from_shards(shards, max_pairs)
        else:
            raise ValueError(f"no pairs_with_gt.txt scene folders or .h5 shards under {root}")
    return s[:max_pairs] if max_pairs is not None else s


def _iter_features(samples, method, cache) -> Iterator:
    # Images recur across pairs: keep this run's features in memory (the HDF5 cache persists them across runs).
    memo: dict[str, dict] = {}

    def get(name, load):
        if name not in memo:
            memo[name] = cache.features(name, lambda: method.extract(load()))
        return memo[name]

    for s in samples:
        yield s, get(s.name0, s.load0), get(s.name1, s.load1)


def evaluate_pose(samples: list[PoseSample], method, *, backend: str = "opencv", threshold_px: float = 1.0,
                  match_kwargs=None, cache=None, progress: bool = True,
                  acc_thresholds=(5.0, 10.0), auc_thresholds=(5.0, 10.0, 20.0)) -> dict:
    """Pose accuracy / AUC of ``method`` on ``samples`` (see the module docstring)."""
    from capslight.evaluation.cache import NullCache
    from capslight.evaluation.matching import mutual_nn_match

    if not samples:
        raise ValueError("evaluate_pose got no pairs")
    cache = cache or NullCache()
    match_kwargs = dict(match_kwargs or {})
    per_pair = []
    for s, f0, f1 in tqdm(_iter_features(samples, method, cache), total=len(samples),
                          desc=f"pose/{method.name}", disable=not progress):
        m = cache.matches(s.key, lambda f0=f0, f1=f1: mutual_nn_match(
            f0["descriptors"], f1["descriptors"], **match_kwargs).indices)
        est = estimate_relative_pose(f0["keypoints"][m[:, 0]], f1["keypoints"][m[:, 1]], s.K0, s.K1,
                                     backend=backend, threshold_px=threshold_px,
                                     image_sizes=_sizes(f0, f1))
        R, t, inl = est if est is not None else (None, None, np.zeros(0, bool))
        err_R, err_t = pose_errors(s.T_0to1, R, t)
        rot = _rot_deg(s.T_0to1)
        per_pair.append({"pair": s.key, "err_R": err_R, "err_t": err_t, "num_matches": int(len(m)),
                         "num_inliers": int(inl.sum()), "gt_rotation_deg": rot, "difficulty": difficulty_of(rot)})
    return summarize_pose(per_pair, acc_thresholds, auc_thresholds) | {"ransac": backend,
                                                                       "threshold_px": threshold_px}


def _sizes(f0, f1):
    return tuple(tuple(int(v) for v in f.get("image_hw", (0, 0))) for f in (f0, f1))


def summarize_pose(per_pair: list[dict], acc_thresholds=(5.0, 10.0), auc_thresholds=(5.0, 10.0, 20.0)) -> dict:
    """Group per-pair errors by difficulty (``all``, easy, moderate, hard, other) into accuracies and AUCs."""
    groups = {"all": per_pair}
    for name in ("easy", "moderate", "hard", "other"):
        sel = [p for p in per_pair if p["difficulty"] == name]
        if sel:
            groups[name] = sel
    out = {"acc_thresholds": list(acc_thresholds), "auc_thresholds": list(auc_thresholds), "groups": {}}
    for g, sel in groups.items():
        eR = np.array([p["err_R"] for p in sel])
        et = np.array([p["err_t"] for p in sel])
        out["groups"][g] = {
            "num_pairs": len(sel),
            "acc_R": [float((eR < t).mean()) for t in acc_thresholds],
            "acc_t": [float((et < t).mean()) for t in acc_thresholds],
            "auc": pose_auc(np.maximum(eR, et), auc_thresholds),
            "mean_matches": float(np.mean([p["num_matches"] for p in sel])),
            "mean_inliers": float(np.mean([p["num_inliers"] for p in sel])),
        }
    out["per_pair"] = per_pair
    return out
