"""Dense matching on HPatches-layout sequences: percentage of correct keypoints (PCK), CAPS Sec. 4.1 / Fig. 4.

Query points on a regular grid of image 1 (every ``query_step`` pixels) whose ground-truth position ``H x``
lies inside image k; each is matched to its nearest neighbour (not mutual) among the dense descriptors of
image k, taken at every pixel of a stride-``dense_stride`` grid; it is correct at t when the matched position is
within t pixels (``<=``) of ``H x``. PCK at t is averaged over pairs. CAPS describes both grids with its dense
maps; the SIFT baseline is dense SIFT (fixed-size upright descriptors at the same grids).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from capslight.benchmarks.base import CurvesConfig, MethodBenchmark, register_benchmark
from capslight.benchmarks.datasets import group_by_split, list_sequences, load_sequence, mean_by_split, split_of
from capslight.benchmarks.metrics import pck_for_pair, warp_points
from capslight.features.nearest_neighbours import mutual_nn_match
from capslight.image import read_image
from capslight.keypoints import grid_points

__all__ = ["PckConfig", "Pck", "evaluate_pck"]


def _inside(xy: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    h, w = hw
    return np.isfinite(xy).all(1) & (xy[:, 0] >= -0.5) & (xy[:, 0] <= w - 0.5) & (xy[:, 1] >= -0.5) & (
        xy[:, 1] <= h - 0.5)


def evaluate_pck(root, method, *, thresholds=tuple(range(1, 11)), query_step: int = 16, dense_stride: int = 4,
                 progress: bool = True, max_sequences: int | None = None) -> dict:
    """Mean PCK of ``method`` over the pairs (1, k) of the sequences under ``root``.

    Returns ``thresholds``, ``pck`` {split: [T]}, ``num_queries`` (mean per pair), ``num_pairs``, ``per_pair``.
    """
    seqs = [load_sequence(p) for p in list_sequences(root)][:max_sequences]
    per_pair = []
    for seq in tqdm(seqs, desc=f"pck/{method.name}", disable=not progress):
        img1 = read_image(seq.image_paths[0])
        q = grid_points(img1.shape[:2], query_step)
        dq = method.describe(img1, q)
        for k in range(2, 7):
            imgk = read_image(seq.image_paths[k - 1])
            gt = warp_points(q, seq.homographies[k])
            ok = _inside(gt, imgk.shape[:2])
            xy_k, d_k = method.dense(imgk, dense_stride)
            if ok.any():
                nn = mutual_nn_match(dq[ok], d_k, mutual=False).indices
                pred = np.full((int(ok.sum()), 2), np.inf)
                pred[nn[:, 0]] = xy_k[nn[:, 1]]
                acc = pck_for_pair(pred, gt[ok], thresholds)
            else:
                acc = np.zeros(len(thresholds))
            per_pair.append({"sequence": seq.name, "k": k, "split": split_of(seq.name),
                             "num_queries": int(ok.sum()), "pck": acc.tolist()})
    out = {"thresholds": [float(t) for t in thresholds], "pck": {}, "num_pairs": {}, "query_step": query_step,
           "dense_stride": dense_stride}
    out["pck"] = mean_by_split(per_pair, "pck")
    out["num_pairs"] = {g: len(sel) for g, sel in group_by_split(per_pair).items()}
    out["num_queries"] = float(np.mean([p["num_queries"] for p in per_pair])) if per_pair else 0.0
    out["per_pair"] = per_pair
    return out


@dataclass
class PckConfig(CurvesConfig):
    name: str = "pck"  # thresholds: PCK px
    query_step: int = 16  # grid step of the query points in image 1
    dense_stride: int = 4  # stride of the dense descriptors of image k


@register_benchmark
class Pck(MethodBenchmark):
    """Dense PCK on HPatches-layout sequences (one result per method; no cache: dense maps are large)."""

    name = "pck"
    Config = PckConfig
    field, column, curve, match_figures, cached = "pck", "PCK@{:g}", "PCK", True, False

    def evaluate(self, cfg, method, ctx, cache, data):
        return evaluate_pck(cfg.root, method, thresholds=cfg.thresholds, query_step=cfg.query_step,
                            dense_stride=cfg.dense_stride, progress=ctx.progress, max_sequences=cfg.max_sequences)
