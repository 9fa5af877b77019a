"""Descriptor comparison on capslight shards with depth (``make train`` runs it on the test split).

For every pair: SIFT keypoints in both images (strongest ``num_keypoints``, one per location), every method
describes the *same* keypoints, mutual-NN matching. MMA at each threshold: a match ``(i, j)`` is correct when
keypoint i of image 0, lifted with depth0 and moved by the relative pose, projects within t pixels of keypoint j
of image 1; keypoints whose ground truth is unknown (no depth, projecting behind the camera or outside image 1,
or occluded: depth1 at the projection disagrees by more than ``depth_tolerance``) are excluded from the count.
Relative pose (OpenCV RANSAC on the matches, threshold 1 px) gives rotation/translation accuracy and AUC.
Every method is also compared with a reference method (SIFT) on the same pairs: the difference of each MMA and pose
AUC with its paired-bootstrap interval, which draws each scene's pairs together (:mod:`capslight.benchmarks.paired`).

Methods are :class:`~capslight.features.methods.Method` objects; only their ``describe`` is used.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from capslight.benchmarks.base import BenchmarkConfig, register_benchmark
from capslight.benchmarks.datasets import shard_paths
from capslight.benchmarks.estimators import estimate_relative_pose
from capslight.benchmarks.metrics import pose_auc, pose_errors, warp_with_depth
from capslight.benchmarks.paired import REFERENCE, paired_differences, paired_table
from capslight.data.shards import ShardReader, validate_depth
from capslight.features.frames import match_best_frame
from capslight.features.methods import Method
from capslight.features.nearest_neighbours import mutual_nn_match
from capslight.geometry import relative_pose
from capslight.keypoints import SiftDetector

__all__ = ["ShardsConfig", "Shards", "evaluate_shards", "format_markdown"]


def evaluate_shards(paths: Sequence[str | Path], methods: dict[str, Method], max_pairs: int | None = None,
                    num_keypoints: int = 1024, thresholds: Sequence[float] = (1.0, 3.0, 5.0), *,
                    pose_threshold_px: float = 1.0, progress: bool = True, pose_workers: int | None = None,
                    reference: str | None = REFERENCE) -> dict:
    """Compare methods' descriptors on shard pairs with depth (see the module docstring).

    Each image's keypoints and descriptors are computed once for a run of consecutive pairs of its scene, however
    many of them it is in (one scene's images are kept at a time; the generator's shards keep a scene's pairs
    together). The relative poses (one RANSAC per pair and method) run on ``pose_workers`` threads beside the
    descriptor extraction (default: torch's intra-op thread count, so ``OMP_NUM_THREADS=1``
    keeps a job on one core); OpenCV's essential-matrix RANSAC is deterministic, so the result does not depend on
    the number of threads.

    ``reference``: the method every other one is compared with on the same pairs (``"paired"``: the differences of
    MMA and pose AUC with their 95% paired-bootstrap intervals); None, or a name not among ``methods``, compares none.

    Returns ``{"num_pairs", "thresholds", "methods": {name: {"mma": [T], "num_matches", "num_valid_matches",
    "pose": {"acc_R@5", ..., "auc@5", ...}}}, "flat": {"<name>/mma@<t>": ..., ...}, "paired": {<name>: {"reference",
    "mma@<t>": {"diff", "low", "high", ...}, "auc@<t>": ...}}, "per_pair": {"pair", "scene", "methods": {<name>:
    {"mma": [N][T], "pose_error_deg": [N] (null: no pose)}}}}``. Pairs without depth in
    image 0 are skipped (counted in ``skipped_no_depth``), and so are pairs with a depth map that has no positive
    finite value (all zero, negative or inf: no keypoint could have ground truth, and scoring them would count every
    match as wrong), counted in ``skipped_invalid_depth`` and named in ``skipped_pairs`` (``"<shard>:<pair>: <key>:
    <problem>"``; ``capslight-data check`` flags those depth maps).
    """
    if not methods:
        raise ValueError("evaluate_shards needs at least one method")
    if not paths:
        raise ValueError("evaluate_shards got no shard paths")
    thresholds = [float(t) for t in thresholds]
    sift = SiftDetector(num_keypoints, unique=True)  # one keypoint per location: every method describes locations
    acc = {m: {"correct": [], "matches": [], "valid": [], "err_R": [], "err_t": []} for m in methods}
    n_pairs = skipped = 0
    skipped_pairs: list[str] = []
    scenes: list[str] = []  # each scored pair's scene (the paired bootstrap draws a scene's pairs together)
    pair_names: list[str] = []
    todo = []
    for sp in paths:
        r = ShardReader(sp)
        todo += [(r, i) for i in range(len(r))]
    if max_pairs is not None:
        todo = todo[:max_pairs]
    poses = []  # (method, T_0to1, the RANSAC's future), in pair order
    described: dict = {}  # this scene's images: (keypoints, (H, W), {method: (descriptors, frame descriptors)})
    described_scene = None
    workers = max(1, pose_workers or torch.get_num_threads())
    with ThreadPoolExecutor(workers) as pool:  # OpenCV's RANSAC releases the GIL
        for r, i in tqdm(todo, desc="shards eval", disable=not progress):
            p = r.pair(i)
            j0, j1 = p["image0"], p["image1"]
            depth0 = r.depth(j0)
            if depth0 is None:
                skipped += 1
                continue
            c0, c1 = r.camera(j0), r.camera(j1)
            depth1 = r.depth(j1)
            bad = [f"depth/{j:06d}: {why}" for j, d, c in ((j0, depth0, c0), (j1, depth1, c1)) if d is not None
                   and (why := validate_depth(d, c["height"], c["width"]))]
            if bad:
                skipped_pairs.append(f"{r.path.name}:{i}: {'; '.join(bad)}")
                continue
            T = relative_pose(c0["T_w2c"], c1["T_w2c"])
            scene = f"{r.path.name}:{p.get('scene', i)}"
            if scene != described_scene:  # the pairs of a scene come together: keep one scene's images at a time
                described, described_scene = {}, scene
            (k0, _, desc0), (k1, hw1, desc1) = (_image_features(described, r, j, methods, sift) for j in (j0, j1))
            gt1, valid = warp_with_depth(k0, depth0, c0["K"], c1["K"], T, hw1, depth1)
            n_pairs += 1
            scenes.append(scene)
            pair_names.append(f"{r.path.name}:{i}")
            for name in methods:
                (d0, fd0), (d1, fd1) = desc0[name], desc1[name]
                m = match_best_frame(d0, d1, mutual_nn_match, fd0, fd1)[0].indices
                ok = valid[m[:, 0]]
                err = np.linalg.norm(gt1[m[ok, 0]] - k1[m[ok, 1]], axis=1)
                a = acc[name]
                a["correct"].append([(err <= t).mean() if len(err) else 0.0 for t in thresholds])
                a["matches"].append(len(m))
                a["valid"].append(int(ok.sum()))
                poses.append((name, T, pool.submit(estimate_relative_pose, k0[m[:, 0]], k1[m[:, 1]], c0["K"], c1["K"],
                                                   threshold_px=pose_threshold_px)))
        for name, T, future in poses:
            est = future.result()
            eR, et = pose_errors(T, *(est[:2] if est is not None else (None, None)))
            acc[name]["err_R"].append(eR)
            acc[name]["err_t"].append(et)
    out: dict = {"num_pairs": n_pairs, "skipped_no_depth": skipped, "skipped_invalid_depth": len(skipped_pairs),
                 "skipped_pairs": skipped_pairs, "thresholds": thresholds, "num_keypoints": num_keypoints,
                 "methods": {}, "flat": {}}
    for name, a in acc.items():
        if not n_pairs:
            continue
        eR, et = np.array(a["err_R"]), np.array(a["err_t"])
        res = {"mma": np.mean(a["correct"], axis=0).tolist(), "num_matches": float(np.mean(a["matches"])),
               "num_valid_matches": float(np.mean(a["valid"])), "pose": {}}
        for t in (5.0, 10.0):
            res["pose"][f"acc_R@{t:g}"] = float((eR < t).mean())
            res["pose"][f"acc_t@{t:g}"] = float((et < t).mean())
        for t, v in zip((5.0, 10.0, 20.0), pose_auc(np.maximum(eR, et), (5.0, 10.0, 20.0))):
            res["pose"][f"auc@{t:g}"] = v
        out["methods"][name] = res
        for t, v in zip(thresholds, res["mma"]):
            out["flat"][f"{name}/mma@{t:g}"] = v
        out["flat"][f"{name}/num_matches"] = res["num_matches"]
        out["flat"].update({f"{name}/{k}": v for k, v in res["pose"].items()})
    per_pair = {name: {"mma": a["correct"], "pose_error": np.maximum(a["err_R"], a["err_t"])}
                for name, a in acc.items()}
    if n_pairs:
        # per pair, to re-analyse without re-describing: its MMA at each threshold and its pose error (degrees,
        # max of R and t; null where no pose was found)
        out["per_pair"] = {"pair": pair_names, "scene": scenes, "methods": {
            name: {"mma": [[round(float(x), 4) for x in row] for row in v["mma"]],
                   "pose_error_deg": [round(float(e), 4) if np.isfinite(e) else None for e in v["pose_error"]]}
            for name, v in per_pair.items()}}
    if n_pairs and reference in acc and len(acc) > 1:
        out["paired"] = paired_differences(per_pair, reference, thresholds, groups=scenes)
    return out


def _image_features(described: dict, reader: ShardReader, j: int, methods: dict[str, Method],
                    sift: SiftDetector) -> tuple[np.ndarray, tuple[int, int], dict[str, tuple]]:
    """Image ``j``'s SIFT keypoints, its ``(H, W)`` and every method's descriptors of the keypoints (with the frame
    search's frame descriptors, or None), computed once per image: an image is in several pairs of its scene (the
    embedded test split's 100 pairs have 60 images), and its keypoints and descriptors depend on it alone.
    ``described`` keeps them by ``j``."""
    if j not in described:
        im = reader.image(j)
        k = sift.detect(im)[0]
        per_method = {}
        for name, method in methods.items():
            d = np.asarray(method.describe(im, k), np.float32)
            if d.shape[0] != len(k):
                raise ValueError(f"method {name!r} returned {d.shape[0]} descriptors for {len(k)} keypoints of "
                                 f"{reader.path.name} image {j}")
            describe_frames = getattr(method, "describe_frames", None)  # caps with the test-time frame search
            per_method[name] = (d, describe_frames(im, k, d) if describe_frames else None)
        described[j] = (k, im.shape[:2], per_method)
    return described[j]


def format_markdown(results: dict) -> str:
    """The comparison as a markdown table: one row per method, MMA (%) per threshold, matches, pose AUC (%)."""
    ths = results["thresholds"]
    head = ["method"] + [f"MMA@{t:g}px" for t in ths] + ["#matches", "AUC@5", "AUC@10", "AUC@20", "accR@10",
                                                           "acct@10"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, r in results["methods"].items():
        p = r["pose"]
        row = [name] + [f"{100 * v:.1f}" for v in r["mma"]] + [f"{r['num_matches']:.0f}"] + [
            f"{100 * p[k]:.1f}" for k in ("auc@5", "auc@10", "auc@20", "acc_R@10", "acc_t@10")]
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    lines.append(f"{results['num_pairs']} pairs, {results['num_keypoints']} SIFT keypoints per image, mutual NN; "
                 f"pose by OpenCV RANSAC on the essential matrix.")
    if results.get("skipped_invalid_depth"):
        lines.append(f"Skipped {results['skipped_invalid_depth']} pair(s) whose depth has no positive finite value: "
                     f"{', '.join(p.split(': ', 1)[0] for p in results['skipped_pairs'])}.")
    paired = results.get("paired") or {}
    if paired:
        first = next(iter(paired.values()))
        cols = {f"mma@{t:g}": f"Δ MMA@{t:g}px" for t in ths if f"mma@{t:g}" in first} | {"auc@10": "Δ AUC@10"}
        lines += paired_table(paired, cols)
    return "\n".join(lines) + "\n"


@dataclass
class ShardsConfig(BenchmarkConfig):
    name: str = "shards"
    thresholds: list[float] = field(default_factory=lambda: [1.0, 3.0, 5.0])  # MMA px
    num_keypoints: int = 1024  # SIFT keypoints per image
    max_pairs: int | None = None


@register_benchmark
class Shards:
    """Every method describes the same SIFT keypoints of shard pairs with depth (one joint result)."""

    name = "shards"
    Config = ShardsConfig

    def run(self, cfg, methods, ctx):
        return evaluate_shards(shard_paths(cfg.root), methods, cfg.max_pairs, cfg.num_keypoints, cfg.thresholds,
                               progress=ctx.progress)

    def table(self, results):
        return format_markdown(results)

    def plots(self, cfg, results, methods, ctx):
        return []
