"""Relative pose estimation benchmark.

* Errors (UCN / SuperGlue): rotation error = angle of ``R_gt^T R``; translation error = angle between the
  translation directions, folded as ``min(e, 180 - e)`` because an essential matrix fixes ``t`` only up to sign
  (SuperGlue's ``compute_pose_error``). Failed estimates get ``inf``.
* Accuracy (CAPS Tab. 2): fraction of pairs with rotation error < t and, separately, translation error < t, at
  5 and 10 degrees; pairs split by the ground-truth relative rotation into easy [0, 15), moderate [15, 30),
  hard [30, 60] degrees (larger rotations are reported as ``other``).
* AUC (SuperGlue): of ``max(R error, t error)``, the area under the recall-vs-error curve up to 5/10/20 degrees,
  normalised by the threshold.
* Estimation: essential matrix by RANSAC from the matcher's matched points (mutual-NN keypoint pairs by default;
  ``matcher=caps_soft``: keypoints of image 0 and their predicted points in image 1), OpenCV
  (``findEssentialMat`` on calibrated points + ``recoverPose``, as SuperGlue's ``estimate_pose``) or poselib
  (``estimate_relative_pose``); the inlier threshold is given in pixels (converted for OpenCV by the mean focal
  length, as SuperGlue does).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from capslight.benchmarks.base import BenchmarkConfig, MethodBenchmark, markdown_table, pct, register_benchmark
from capslight.benchmarks.cache import NullCache
from capslight.benchmarks.datasets import PoseSample, pose_samples
from capslight.benchmarks.estimators import estimate_relative_pose
from capslight.benchmarks.metrics import difficulty_of, pose_auc, pose_errors, rotation_error_deg
from capslight.benchmarks.paired import REFERENCE, paired_differences, paired_table
from capslight.features.matcher_registry import match_points, pair_match_array

__all__ = ["PoseConfig", "Pose", "evaluate_pose", "summarize_pose", "compare_with_reference"]


def _rot_deg(T: np.ndarray) -> float:
    return rotation_error_deg(np.eye(3), T[:3, :3])


def _iter_features(samples, method, cache) -> Iterator:
    # Images recur across pairs: keep this run's features in memory (the HDF5 cache persists them across runs).
    memo: dict[str, dict] = {}

    def get(name, load, source):
        if name not in memo:
            memo[name] = cache.features(name, lambda: method.extract(load()), source=source)
        return memo[name]

    for s in samples:
        yield s, get(s.name0, s.load0, s.source0), get(s.name1, s.load1, s.source1)


def evaluate_pose(samples: list[PoseSample], method, *, backend: str = "opencv", threshold_px: float = 1.0,
                  match_kwargs=None, cache=None, progress: bool = True,
                  acc_thresholds=(5.0, 10.0), auc_thresholds=(5.0, 10.0, 20.0)) -> dict:
    """Pose accuracy / AUC of ``method`` on ``samples`` (see the module docstring)."""

    if not samples:
        raise ValueError("evaluate_pose got no pairs")
    cache = cache or NullCache()
    match_kwargs = dict(match_kwargs or {})
    per_pair = []
    for s, f0, f1 in tqdm(_iter_features(samples, method, cache), total=len(samples),
                          desc=f"pose/{method.name}", disable=not progress):
        # images are loaded only by a matcher that matches them (caps_soft) and only when not cached
        m = cache.matches(s.key, lambda f0=f0, f1=f1, s=s: pair_match_array(f0, f1, match_kwargs, method,
                                                                            images=(s.load0, s.load1)),
                          source=(s.source0, s.source1))
        xy0, xy1, _ = match_points(m, f0, f1)
        est = estimate_relative_pose(xy0, xy1, s.K0, s.K1, backend=backend, threshold_px=threshold_px,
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


def compare_with_reference(results: dict[str, dict], reference: str = REFERENCE) -> dict[str, dict]:
    """Every method's pose AUC against ``reference``'s on the same pairs (``"paired"`` in its result: each AUC
    threshold's difference with its 95% paired-bootstrap interval, :mod:`capslight.benchmarks.paired`); results
    without ``reference``, or with it alone, are returned as they are."""
    if reference not in results or len(results) < 2:
        return results
    ref = results[reference]
    keys = [p["pair"] for p in ref["per_pair"]]
    errors = {}
    for name, r in results.items():
        if [p["pair"] for p in r["per_pair"]] != keys:
            raise ValueError(f"pose: {name!r} and {reference!r} were scored on different pairs; they cannot be "
                             "compared pair by pair")
        errors[name] = {"pose_error": [max(p["err_R"], p["err_t"]) for p in r["per_pair"]]}
    for name, d in paired_differences(errors, reference, auc_thresholds=ref["auc_thresholds"]).items():
        results[name]["paired"] = d
    return results


@dataclass
class PoseConfig(BenchmarkConfig):
    name: str = "pose"
    ransac: str = "opencv"  # opencv | poselib
    ransac_threshold_px: float = 1.0  # epipolar px (SuperGlue's)
    max_pairs: int | None = None


@register_benchmark
class Pose(MethodBenchmark):
    """Relative pose accuracy and AUC (one result per method)."""

    name = "pose"
    Config = PoseConfig

    def load(self, cfg) -> list[PoseSample]:
        return pose_samples(cfg.root, cfg.max_pairs)

    def evaluate(self, cfg, method, ctx, cache, data):
        return evaluate_pose(data, method, backend=cfg.ransac, threshold_px=cfg.ransac_threshold_px,
                             match_kwargs=ctx.match_kwargs, cache=cache, progress=ctx.progress)

    def run(self, cfg, methods, ctx):
        return compare_with_reference(super().run(cfg, methods, ctx), REFERENCE)

    def table(self, results):
        head = ["method", "subset", "#pairs", "R@5", "t@5", "R@10", "t@10", "AUC@5", "AUC@10", "AUC@20", "#matches"]
        rows = [[name, g, str(v["num_pairs"]), pct(v["acc_R"][0]), pct(v["acc_t"][0]), pct(v["acc_R"][1]),
                 pct(v["acc_t"][1])] + [pct(a) for a in v["auc"]] + [f"{v['mean_matches']:.0f}"]
                for name, r in results.items() for g, v in r["groups"].items()]
        table = markdown_table(head, rows)
        paired = {name: r["paired"] for name, r in results.items() if r.get("paired")}
        if not paired:
            return table
        ths = next(iter(results.values()))["auc_thresholds"]
        return table + "\n".join(paired_table(paired, {f"auc@{t:g}": f"Δ AUC@{t:g}" for t in ths})) + "\n"
