"""HPatches-layout sequences and the D2-Net sparse matching protocol (mean matching accuracy, MMA).

Protocol (Dusmanu et al., D2-Net, CVPR 2019, as used by CAPS Sec. 4.1): for every sequence and k = 2..6, all
keypoints of images 1 and k, mutual nearest-neighbour matches, no ratio test; a match is correct at threshold t
when the keypoint of image 1 warped by ``H_1_k`` lies within t pixels (``<=``) of its matched keypoint in image k
(``matcher=caps_soft``: of its predicted point in image k).
MMA at t is the per-pair fraction of correct matches averaged over pairs (a pair with no match scores 0), reported
for the ``i_`` (illumination) and ``v_`` (viewpoint) splits, the other sequences, and overall, together with the
mean number of features per image and of matches per pair.
Every method is also compared with SIFT on the same pairs, split by split: each MMA's difference with its paired
bootstrap interval (:mod:`capslight.benchmarks.paired`), which draws a sequence's five pairs together (they share
its image 1). A split of fewer than five sequences gets the difference without an interval.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from capslight.benchmarks.base import CurvesConfig, MethodBenchmark, register_benchmark, sequence_matches
from capslight.benchmarks.cache import NullCache
from capslight.benchmarks.datasets import group_by_split, list_sequences, load_sequence, mean_by_split, split_of
from capslight.benchmarks.metrics import match_accuracy
from capslight.benchmarks.paired import REFERENCE, paired_differences, paired_table
from capslight.features.matcher_registry import match_points

__all__ = ["HPatchesConfig", "HPatches", "evaluate_hpatches", "summarize_mma", "compare_mma_with_reference"]

TABLE_PAIRED_PX = (1.0, 3.0, 5.0)  # the table's difference columns, those among the thresholds (results keep all)
SPLIT_WORDS = {"overall": ", all sequences", "i": ", illumination sequences (i_)",
               "v": ", viewpoint sequences (v_)", "other": ", other sequences"}

def evaluate_hpatches(root, method, *, thresholds=tuple(range(1, 11)), match_kwargs=None, cache=None,
                      progress: bool = True, max_sequences: int | None = None) -> dict:
    """MMA of ``method`` (a :class:`~capslight.features.methods.Method`) on the sequences under ``root``.

    Returns a dict: ``thresholds``, ``mma`` {split: [T]} for ``overall``, ``i``, ``v``, ``other`` (splits with
    pairs), ``num_features`` (mean per image), ``num_matches`` (mean per pair), ``num_pairs`` and ``per_pair``.
    """

    cache = cache or NullCache()
    match_kwargs = dict(match_kwargs or {})
    seqs = [load_sequence(p) for p in list_sequences(root)][:max_sequences]
    per_pair = []
    nfeat = []
    for seq in tqdm(seqs, desc=f"hpatches/{method.name}", disable=not progress):
        feats, matches = sequence_matches(seq, method, cache, match_kwargs)
        nfeat += [len(f["keypoints"]) for f in feats]
        for k, m in matches.items():
            f0, f1 = feats[0], feats[k - 1]
            xy0, xy1, _ = match_points(m, f0, f1)
            acc = match_accuracy(xy0, xy1, np.repeat(np.arange(len(xy0))[:, None], 2, 1), seq.homographies[k],
                                 thresholds)
            per_pair.append({"sequence": seq.name, "k": k, "split": split_of(seq.name),
                             "num_matches": int(len(m)), "accuracy": acc.tolist()})
    return summarize_mma(per_pair, thresholds, nfeat)


def summarize_mma(per_pair: list[dict], thresholds, num_features: list[int]) -> dict:
    """Average per-pair accuracies by split (see :func:`evaluate_hpatches`)."""
    out = {"thresholds": [float(t) for t in thresholds], "mma": mean_by_split(per_pair, "accuracy"),
           "num_matches": {g: float(v) for g, v in mean_by_split(per_pair, "num_matches").items()},
           "num_pairs": {g: len(sel) for g, sel in group_by_split(per_pair).items()}}
    out["num_features"] = float(np.mean(num_features)) if num_features else 0.0
    out["per_pair"] = per_pair
    return out


def compare_mma_with_reference(results: dict[str, dict], reference: str = REFERENCE) -> dict[str, dict]:
    """Every method's MMA against ``reference``'s on the same pairs, split by split: ``results[name]["paired"] =
    {split: {"reference", "mma@<t>": paired_bootstrap(...)}}`` at every threshold, a sequence's pairs drawn
    together. Results without ``reference``, or with it alone, are returned as they are; methods scored on other
    pairs or thresholds than ``reference`` are refused, naming both."""
    if reference not in results or len(results) < 2:
        return results
    ref = results[reference]
    keys = [(p["sequence"], p["k"]) for p in ref["per_pair"]]
    for name, r in results.items():
        if [(p["sequence"], p["k"]) for p in r["per_pair"]] != keys or r["thresholds"] != ref["thresholds"]:
            raise ValueError(f"hpatches: {name!r} and {reference!r} were scored on different pairs or thresholds; "
                             "they cannot be compared pair by pair")
    for split in ref["mma"]:
        idx = [i for i, p in enumerate(ref["per_pair"]) if split == "overall" or p["split"] == split]
        per_pair = {name: {"mma": [r["per_pair"][i]["accuracy"] for i in idx]} for name, r in results.items()}
        groups = [keys[i][0] for i in idx]
        for name, d in paired_differences(per_pair, reference, ref["thresholds"], auc_thresholds=(),
                                          groups=groups).items():
            results[name].setdefault("paired", {})[split] = d
    return results


@dataclass
class HPatchesConfig(CurvesConfig):
    name: str = "hpatches"  # thresholds: MMA px


@register_benchmark
class HPatches(MethodBenchmark):
    """D2-Net's MMA protocol on HPatches-layout sequences (one result per method)."""

    name = "hpatches"
    Config = HPatchesConfig
    field, column, curve, match_figures = "mma", "MMA@{:g}", "MMA", True
    extra_head = ("#features", "#matches")

    def run(self, cfg, methods, ctx):
        return compare_mma_with_reference(super().run(cfg, methods, ctx), REFERENCE)

    def table(self, results):
        table = super().table(results)
        paired = {name: r["paired"] for name, r in results.items() if r.get("paired")}
        if not paired:
            return table
        ths = next(iter(results.values()))["thresholds"]
        shown = [t for t in ths if t in TABLE_PAIRED_PX] or ths
        cols = {f"mma@{t:g}": f"Δ MMA@{t:g}" for t in shown}
        lines = []
        for split in next(iter(paired.values())):
            lines += paired_table({name: p[split] for name, p in paired.items()}, cols, group="sequence",
                                  where=SPLIT_WORDS[split])
        return table + "\n".join(lines) + "\n"

    def evaluate(self, cfg, method, ctx, cache, data):
        return evaluate_hpatches(cfg.root, method, thresholds=cfg.thresholds, match_kwargs=ctx.match_kwargs,
                                 cache=cache, progress=ctx.progress, max_sequences=cfg.max_sequences)

    def extra(self, result, split):
        return [f"{result['num_features']:.0f}", f"{result['num_matches'][split]:.0f}"]
