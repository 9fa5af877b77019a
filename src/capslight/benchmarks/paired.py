"""How far a difference between two methods scored on the same pairs can be trusted: a paired bootstrap.

Two methods evaluated on the same N pairs differ by ``statistic(a) - statistic(b)``. How much of that difference
is the pairs that happened to be drawn, and not the methods, is what resampling the pairs tells: each resample draws
N pair indices with replacement and scores *both* methods on the same draw (paired), so the pairs' shared
difficulty cancels and only the methods' disagreement is resampled. On a split of 100 pairs the pose AUC of one
method moves by several points from pair to pair, so "above SIFT" by one or two points is a statement about those
100 pairs; the interval says how far it carries (docs/results/fp32.md#what-the-test-split-can-tell-apart).

The interval is the percentile interval of the resampled differences (seeded, so a table repeats itself). It
needs :data:`MIN_UNITS` resampling units (pairs, or the groups drawn together) or more: k units have only
C(2k-1, k) distinct resamples (1, 3, 10 and 35 for k = 1..4, 126 for 5), so below it a "95% interval" would be a
handful of values, and one unit none at all (its interval is the difference itself). With fewer units the
difference is reported without an interval.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from capslight.benchmarks.metrics import pose_auc

__all__ = ["paired_bootstrap", "paired_differences", "paired_table", "DEFAULT_RESAMPLES", "MIN_UNITS", "REFERENCE"]

DEFAULT_RESAMPLES = 2000
MIN_UNITS = 5  # the fewest resampling units (pairs, or groups) with an interval: 126 distinct resamples
REFERENCE = "sift"  # the method every other one is compared with on the same pairs, when both were scored


def paired_bootstrap(a, b, statistic: Callable[[np.ndarray], float] = np.mean, *, groups: Sequence | None = None,
                     num_resamples: int = DEFAULT_RESAMPLES, level: float = 0.95, seed: int = 0) -> dict:
    """``statistic(a) - statistic(b)`` of two methods' per-pair values, with its paired-bootstrap interval.

    Args:
        a, b: ``(N,)`` per-pair values of the two methods on the same N pairs, in the same order (a pose error in
            degrees, inf for a failure, or a per-pair MMA).
        statistic: ``(N,) -> float``, the benchmark's summary of one method (``np.mean`` for MMA, the AUC of the
            errors for pose).
        groups: ``(N,)`` a label per pair (its scene), or None. Given, a resample draws whole groups with
            replacement (a cluster bootstrap): pairs of one scene share its textures and geometry, so they are not
            independent draws, and resampling them one by one would understate the spread.
        num_resamples: bootstrap resamples of the N pairs (or of the groups).
        level: coverage of the percentile interval.
        seed: the resampling's seed.

    Returns:
        ``{"diff", "low", "high", "std", "p_ge_0", "level", "num_pairs", "num_groups", "num_resamples"}``: the
        difference on the pairs as given, the interval's ends, the resampled differences' standard deviation and the
        fraction of resamples in which ``a`` is at or above ``b``; ``num_groups`` is None without groups. With fewer
        than :data:`MIN_UNITS` units (pairs, or groups) nothing is resampled: ``low``, ``high``, ``std`` and
        ``p_ge_0`` are None.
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
    labels = None if groups is None else np.asarray(groups).ravel()
    if labels is not None and labels.size != n:
        raise ValueError(f"paired_bootstrap got {labels.size} group labels for {n} pairs")
    member = None if labels is None else np.unique(labels, return_inverse=True)[1].ravel()  # each pair's group index
    num_groups = None if member is None else int(member.max()) + 1
    result = {"diff": float(statistic(a) - statistic(b)), "low": None, "high": None, "std": None, "p_ge_0": None,
              "level": float(level), "num_pairs": int(n), "num_groups": num_groups, "num_resamples": int(num_resamples)}
    if (n if num_groups is None else num_groups) < MIN_UNITS:
        return result  # too few units to resample (the module docstring)
    rng = np.random.default_rng(seed)
    if labels is None:
        idx = rng.integers(0, n, size=(num_resamples, n))
        if statistic is np.mean:  # the MMA's statistic, vectorised over the resamples
            diffs = a[idx].mean(axis=1) - b[idx].mean(axis=1)
        else:
            diffs = np.array([statistic(a[i]) - statistic(b[i]) for i in idx], np.float64)
    else:
        draws = rng.integers(0, num_groups, size=(num_resamples, num_groups))
        if statistic is np.mean:  # per-group sums and counts: a resample's mean without building it
            count = np.bincount(member, minlength=num_groups).astype(np.float64)
            sa, sb = (np.bincount(member, weights=v, minlength=num_groups) for v in (a, b))
            diffs = (sa[draws].sum(1) - sb[draws].sum(1)) / count[draws].sum(1)
        else:
            rows = [np.flatnonzero(member == g) for g in range(num_groups)]
            picks = (np.concatenate([rows[g] for g in d]) for d in draws)
            diffs = np.array([statistic(a[i]) - statistic(b[i]) for i in picks], np.float64)
    tail = (1.0 - level) / 2.0
    low, high = np.quantile(diffs, [tail, 1.0 - tail])
    result.update(low=float(low), high=float(high), std=float(diffs.std()), p_ge_0=float((diffs >= 0).mean()))
    return result


def paired_differences(per_pair: dict[str, dict], reference: str, mma_thresholds: Sequence[float] = (),
                       auc_thresholds: Sequence[float] = (5.0, 10.0, 20.0), **bootstrap) -> dict[str, dict]:
    """Every method against ``reference`` on the same pairs: MMA at each threshold and pose AUC at each threshold.

    Args:
        per_pair: ``{method: {"mma": (N, T) per-pair MMA at mma_thresholds, "pose_error": (N,) max(R, t) error in
            degrees, inf for a failure}}``, the pairs in the same order for every method (no ``"mma"`` needed
            without mma_thresholds).
        reference: the method the others are compared with (it gets no entry of its own).
        mma_thresholds: the T pixel thresholds of the ``mma`` columns (none: pose AUC only).
        auc_thresholds: pose AUC thresholds in degrees.
        **bootstrap: passed to :func:`paired_bootstrap` (``groups``, ``num_resamples``, ``level``, ``seed``).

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
        if len(mma_thresholds):
            mma, ref_mma = np.asarray(r["mma"], np.float64), np.asarray(ref["mma"], np.float64)
            for k, t in enumerate(mma_thresholds):
                res[f"mma@{float(t):g}"] = paired_bootstrap(mma[:, k], ref_mma[:, k], **bootstrap)
        for t in auc_thresholds:
            res[f"auc@{float(t):g}"] = paired_bootstrap(r["pose_error"], ref["pose_error"],
                                                        lambda e, t=t: pose_auc(e, (t,))[0], **bootstrap)
        out[name] = res
    return out


def paired_table(paired: dict[str, dict], columns: dict[str, str], *, group: str = "scene",
                 where: str = "") -> list[str]:
    """Markdown lines: one row per method of ``paired`` (``{method: {"reference", key: paired_bootstrap(...)}}``),
    a column per ``columns`` key (``{key: header}``), each cell the difference in points and its interval (the
    difference alone where there were too few units to resample, which the lead-in says).

    ``group``: what a resampling group is, in the lead-in (``"scene"``, ``"sequence"``); ``where``: words after
    "on the same pairs" (e.g. ``" of the viewpoint split"``)."""
    if not paired:
        return []
    first = next(iter(paired.values()))
    b = first[next(iter(columns))]
    grouped = b.get("num_groups") is not None
    units = b["num_groups"] if grouped else b["num_pairs"]
    plural = "s" * (units != 1)
    lead = f"Against {first['reference']} on the same pairs{where}: the difference in points"
    if b["low"] is None:
        what = f"{units} {group}{plural} ({b['num_pairs']} pairs)" if grouped else f"{units} pair{plural}"
        lead += (f", without an interval: {what} {'is' if units == 1 else 'are'} too few to resample (an interval "
                 f"needs at least {MIN_UNITS} {group + 's' if grouped else 'pairs'}), so the difference holds for "
                 "these pairs only.")
    else:
        of = (f"{units} {group}s ({b['num_pairs']} pairs; a {group}'s pairs are drawn together)" if grouped
              else f"{units} pairs")
        lead += (f", and its {100 * b['level']:.0f}% interval from {b['num_resamples']} paired bootstrap resamples "
                 f"of the {of} (how far the difference carries beyond these pairs).")

    def cell(d: dict) -> str:
        if d["low"] is None:
            return f"{100 * d['diff']:+.1f}"
        return f"{100 * d['diff']:+.1f} [{100 * d['low']:+.1f}, {100 * d['high']:+.1f}]"

    lines = ["", lead, "", "| method | " + " | ".join(columns.values()) + " |", "|" + "---|" * (len(columns) + 1)]
    lines += [f"| {name} | " + " | ".join(cell(r[c]) for c in columns) + " |" for name, r in paired.items()]
    return lines
