"""Homography estimation accuracy on HPatches-layout sequences (SuperPoint's corner-correctness protocol).

SuperPoint (DeTone et al. 2018, Sec. 7.2), as used by CAPS Tab. 1: at most 1000 keypoints per image, mutual
nearest-neighbour matches, a robustly estimated homography; the four corners of image 1 (the centres of its
corner pixels) are warped by the estimated and by the true homography, and the estimate is correct at epsilon
when the *mean* corner distance is ``<= epsilon`` (SuperPoint's code uses ``<=``). No estimate = incorrect.
Accuracy at epsilon = 1, 3, 5 is the fraction of correct pairs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from capslight.benchmarks.base import MethodBenchmark, SequencesConfig, register_benchmark, sequence_matches
from capslight.benchmarks.cache import NullCache
from capslight.benchmarks.datasets import group_by_split, list_sequences, load_sequence, split_of
from capslight.benchmarks.estimators import estimate_homography
from capslight.benchmarks.metrics import corner_error
from capslight.features.matcher_registry import match_points

__all__ = ["HomographyConfig", "Homography", "evaluate_homography", "summarize_homography"]


def evaluate_homography(root, method, *, epsilons=(1.0, 3.0, 5.0), backend: str = "opencv",
                        threshold_px: float = 3.0, match_kwargs=None, cache=None, progress: bool = True,
                        max_sequences: int | None = None) -> dict:
    """Homography accuracy of ``method`` (its ``max_keypoints`` should be 1000 for the SuperPoint protocol).

    Returns ``epsilons``, ``accuracy`` {split: [E]} (overall/i/v/other), ``mean_corner_error`` (finite ones),
    ``num_pairs``, ``per_pair``.
    """

    cache = cache or NullCache()
    match_kwargs = dict(match_kwargs or {})
    seqs = [load_sequence(p) for p in list_sequences(root)][:max_sequences]
    per_pair = []
    for seq in tqdm(seqs, desc=f"homography/{method.name}", disable=not progress):
        feats, matches = sequence_matches(seq, method, cache, match_kwargs)
        for k, m in matches.items():
            f0, f1 = feats[0], feats[k - 1]
            xy0, xy1, _ = match_points(m, f0, f1)
            H, inl = estimate_homography(xy0, xy1, backend=backend, threshold_px=threshold_px)
            err = corner_error(H, seq.homographies[k], tuple(int(v) for v in f0["image_hw"]))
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


@dataclass
class HomographyConfig(SequencesConfig):
    name: str = "homography"
    epsilons: list[float] = field(default_factory=lambda: [1.0, 3.0, 5.0])  # corner error px
    max_keypoints: int | None = 1000  # SuperPoint's protocol
    ransac: str = "opencv"  # opencv | poselib
    ransac_threshold_px: float = 3.0  # reprojection error px


@register_benchmark
class Homography(MethodBenchmark):
    """SuperPoint's homography-estimation accuracy (one result per method)."""

    name = "homography"
    Config = HomographyConfig
    field, thresholds_key, column, match_figures = "accuracy", "epsilons", "acc@{:g}px", True
    extra_head = ("mean corner err",)

    def evaluate(self, cfg, method, ctx, cache, data):
        return evaluate_homography(cfg.root, method, epsilons=cfg.epsilons, backend=cfg.ransac,
                                   threshold_px=cfg.ransac_threshold_px, match_kwargs=ctx.match_kwargs, cache=cache,
                                   progress=ctx.progress, max_sequences=cfg.max_sequences)

    def extra(self, result, split):
        return [f"{result['mean_corner_error'][split]:.2f}"]
