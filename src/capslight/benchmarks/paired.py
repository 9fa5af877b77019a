"""How far a difference between two methods scored on the same pairs can be trusted: a paired bootstrap.

Two methods evaluated on the same N pairs differ by ``statistic(a) - statistic(b)``. How much of that difference
is the pairs that happened to be drawn, and not the methods, is what resampling the pairs tells: each resample draws
N pair indices with replacement and scores *both* methods on the same draw (paired), so the pairs' shared
difficulty cancels and only the methods' disagreement is resampled. On a split of 100 pairs the pose AUC of one
method moves by several points from pair to pair, so "above SIFT" by one or two points is a statement about those
100 pairs; the interval says how far it carries (docs/results/fp32.md#what-the-test-split-can-tell-apart).

The interval is the percentile interval of the resampled differences (seeded, so a table repeats itself).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from capslight.benchmarks.metrics import pose_auc

__all__ = ["paired_bootstrap", "paired_differences", "DEFAULT_RESAMPLES"]

DEFAULT_RESAMPLES = 2000


def paired_bootstrap(a, b, statistic: Callable[[np.ndarray], float] = np.mean, *,
                     num_resamples: int = DEFAULT_RESAMPLES, level: float = 0.95, seed: int = 0) -> dict:
    """``statistic(a) - statistic(b)`` of two methods' per-pair values, with its paired-bootstrap interval.

    Args:
        a, b: ``(N,)`` per-pair values of the two methods on the same N pairs, in the same order (a pose error in
            degrees, inf for a failure, or a per-pair MMA).
        statistic: ``(N,) -> float``, the benchmark's summary of one method (``np.mean`` for MMA, the AUC of the
            errors for pose).
        num_resamples: bootstrap resamples of the N pairs.
        level: coverage of the percentile interval.
        seed: the resampling's seed.

    Returns:
        ``{"diff", "low", "high", "std", "p_ge_0", "level", "num_pairs", "num_resamples"}``: the difference on the
        pairs as given, the interval's ends, the resampled differences' standard deviation and the fraction of
        resamples in which ``a`` is at or above ``b``.
    """
    a = np.asarray(a, np.float64).ravel()
    b = np.asarray(b, np.float64).ravel()
    if a.shape != b.shape:
        raise ValueError(f"paired_bootstrap needs the same pairs for both methods: got {a.size} and {b.size} values")
    if a.size == 0:
        raise ValueError("paired_bootstrap needs at least one pair")
    if np.isnan(a).any() or np.isnan(b).any():
        raise ValueError("paired_bootstrap got NaN values (a pose failure is inf, not NaN)")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level={level} is not in (0, 1)")
    if num_resamples < 1:
        raise ValueError(f"num_resamples={num_resamples} must be at least 1")
    n = a.size
    idx = np.random.default_rng(seed).integers(0, n, size=(num_resamples, n))
    if statistic is np.mean:  # the MMA's statistic, vectorised over the resamples
        diffs = a[idx].mean(axis=1) - b[idx].mean(axis=1)
    else:
        diffs = np.array([statistic(a[i]) - statistic(b[i]) for i in idx], np.float64)
    tail = (1.0 - level) / 2.0
    low, high = np.quantile(diffs, [tail, 1.0 - tail])
    return {"diff": float(statistic(a) - statistic(b)), "low": float(low), "high": float(high),
            "std": float(diffs.std()), "p_ge_0": float((diffs >= 0).mean()), "level": float(level),
            "num_pairs": int(n), "num_resamples": int(num_resamples)}


def paired_differences(per_pair: dict[str, dict], reference: str, mma_thresholds: Sequence[float],
                       auc_thresholds: Sequence[float] = (5.0, 10.0, 20.0), **bootstrap) -> dict[str, dict]:
    """Every method against ``reference`` on the same pairs: MMA at each threshold and pose AUC at each threshold.

    Args:
        per_pair: ``{method: {"mma": (N, T) per-pair MMA at mma_thresholds, "pose_error": (N,) max(R, t) error in
            degrees, inf for a failure}}``, the pairs in the same order for every method.
        reference: the method the others are compared with (it gets no entry of its own).
        mma_thresholds: the T pixel thresholds of the ``mma`` columns.
        auc_thresholds: pose AUC thresholds in degrees.
        **bootstrap: passed to :func:`paired_bootstrap` (``num_resamples``, ``level``, ``seed``).

    Returns:
        ``{method: {"reference": reference, "mma@<t>": paired_bootstrap(...), "auc@<t>": ...}}``, MMA and AUC as
        fractions (like the benchmark's own values).
    """
    if reference not in per_pair:
        raise ValueError(f"reference method {reference!r} is not among the scored methods {sorted(per_pair)}")
    ref = per_pair[reference]
    out: dict[str, dict] = {}
    for name, r in per_pair.items():
        if name == reference:
            continue
        res: dict = {"reference": reference}
        mma, ref_mma = np.asarray(r["mma"], np.float64), np.asarray(ref["mma"], np.float64)
        for k, t in enumerate(mma_thresholds):
            res[f"mma@{float(t):g}"] = paired_bootstrap(mma[:, k], ref_mma[:, k], **bootstrap)
        for t in auc_thresholds:
            res[f"auc@{float(t):g}"] = paired_bootstrap(r["pose_error"], ref["pose_error"],
                                                        lambda e, t=t: pose_auc(e, (t,))[0], **bootstrap)
        out[name] = res
    return out
