"""The paired bootstrap of two methods' difference on the same pairs (capslight.benchmarks.paired)."""

from __future__ import annotations

import numpy as np
import pytest

from capslight.benchmarks.metrics import pose_auc
from capslight.benchmarks.paired import paired_bootstrap, paired_differences


def _auc10(e):
    return pose_auc(e, (10.0,))[0]


def test_a_method_against_itself_differs_by_exactly_zero():
    a = np.random.default_rng(1).uniform(0, 1, 50)
    r = paired_bootstrap(a, a.copy())
    assert (r["diff"], r["low"], r["high"], r["std"], r["p_ge_0"]) == (0.0, 0.0, 0.0, 0.0, 1.0)
    assert (r["num_pairs"], r["num_resamples"], r["level"]) == (50, 2000, 0.95)


def test_a_constant_shift_on_every_pair_has_no_spread():
    """Pairing cancels what the pairs share: a method better by 0.1 on every pair is better by 0.1 on every
    resample, however different the pairs are from each other."""
    b = np.random.default_rng(2).uniform(0, 0.9, 80)
    r = paired_bootstrap(b + 0.1, b)
    assert r["diff"] == pytest.approx(0.1) and r["low"] == pytest.approx(0.1) and r["high"] == pytest.approx(0.1)
    assert r["std"] == pytest.approx(0.0, abs=1e-12) and r["p_ge_0"] == 1.0


def test_the_spread_of_a_mean_difference_is_the_standard_error():
    """Analytic value: the bootstrap standard deviation of a mean difference is std(a - b) / sqrt(N), and the 95%
    interval is about the difference +- 1.96 of it."""
    rng = np.random.default_rng(3)
    b = rng.uniform(0, 1, 400)
    a = b + rng.normal(0.05, 0.2, 400)
    r = paired_bootstrap(a, b, num_resamples=4000)
    se = np.std(a - b) / np.sqrt(400)
    assert r["diff"] == pytest.approx(np.mean(a - b))
    assert r["std"] == pytest.approx(se, rel=0.1)
    assert r["low"] == pytest.approx(r["diff"] - 1.96 * se, abs=0.3 * se)
    assert r["high"] == pytest.approx(r["diff"] + 1.96 * se, abs=0.3 * se)


def test_the_vectorised_mean_matches_the_loop_over_resamples():
    rng = np.random.default_rng(4)
    a, b = rng.uniform(0, 1, 30), rng.uniform(0, 1, 30)
    fast = paired_bootstrap(a, b, np.mean, num_resamples=500, seed=7)
    loop = paired_bootstrap(a, b, lambda x: float(np.mean(x)), num_resamples=500, seed=7)
    for k in ("diff", "low", "high", "std", "p_ge_0"):
        assert fast[k] == pytest.approx(loop[k], abs=1e-12), k


def test_pose_auc_statistic_with_failures_and_a_sure_winner():
    """Pose errors with inf failures: a method that is exact on every pair beats one that fails on every pair by the
    whole AUC (1.0) on every resample."""
    exact, failed = np.zeros(20), np.full(20, np.inf)
    r = paired_bootstrap(exact, failed, _auc10)
    assert (r["diff"], r["low"], r["high"], r["p_ge_0"]) == (1.0, 1.0, 1.0, 1.0)
    r = paired_bootstrap(failed, exact, _auc10)
    assert (r["diff"], r["low"], r["high"], r["p_ge_0"]) == (-1.0, -1.0, -1.0, 0.0)


def test_the_same_seed_repeats_the_interval_and_another_one_moves_it():
    rng = np.random.default_rng(5)
    a, b = rng.uniform(0, 30, 60), rng.uniform(0, 30, 60)
    one = paired_bootstrap(a, b, _auc10, num_resamples=300, seed=0)
    assert one == paired_bootstrap(a, b, _auc10, num_resamples=300, seed=0)
    other = paired_bootstrap(a, b, _auc10, num_resamples=300, seed=1)
    assert other["diff"] == one["diff"] and (other["low"], other["high"]) != (one["low"], one["high"])


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="same pairs for both methods: got 3 and 2 values"):
        paired_bootstrap([1, 2, 3], [1, 2])
    with pytest.raises(ValueError, match="at least one pair"):
        paired_bootstrap([], [])
    with pytest.raises(ValueError, match="NaN values"):
        paired_bootstrap([1.0, np.nan], [1.0, 2.0])
    with pytest.raises(ValueError, match=r"level=1.5 is not in \(0, 1\)"):
        paired_bootstrap([1.0], [1.0], level=1.5)
    with pytest.raises(ValueError, match="num_resamples=0"):
        paired_bootstrap([1.0], [1.0], num_resamples=0)
    with pytest.raises(ValueError, match=r"reference method 'sift' is not among the scored methods \['caps'\]"):
        paired_differences({"caps": {"mma": [[0.5]], "pose_error": [1.0]}}, "sift", [3.0])


def test_paired_differences_compares_every_method_with_the_reference():
    rng = np.random.default_rng(6)
    per_pair = {name: {"mma": rng.uniform(0, 1, (40, 2)), "pose_error": rng.uniform(0, 40, 40)}
                for name in ("caps", "sift", "orb")}
    per_pair["orb"]["pose_error"][:5] = np.inf
    out = paired_differences(per_pair, "sift", [1.0, 3.0], num_resamples=200)
    assert sorted(out) == ["caps", "orb"]
    for name in out:
        assert sorted(out[name]) == ["auc@10", "auc@20", "auc@5", "mma@1", "mma@3", "reference"]
        assert out[name]["reference"] == "sift"
        d = per_pair[name]["mma"][:, 1].mean() - per_pair["sift"]["mma"][:, 1].mean()
        assert out[name]["mma@3"]["diff"] == pytest.approx(d)
        d = _auc10(per_pair[name]["pose_error"]) - _auc10(per_pair["sift"]["pose_error"])
        assert out[name]["auc@10"]["diff"] == pytest.approx(d)
        assert out[name]["auc@10"]["low"] <= out[name]["auc@10"]["diff"] <= out[name]["auc@10"]["high"]


def test_the_shard_evaluation_reports_each_method_against_sift(tiny_synth):
    """The real evaluation (HDF5 shards, OpenCV SIFT, RANSAC): the paired differences are the table's own
    differences, and the markdown shows their intervals; the learning curve's call compares nothing."""
    from capslight.benchmarks.shard_pairs import evaluate_shards, format_markdown
    from capslight.features.classical import RootSiftMethod, SiftMethod

    shards = sorted((tiny_synth / "test").glob("*.h5"))
    methods = {"rootsift": RootSiftMethod(), "sift": SiftMethod()}
    res = evaluate_shards(shards, methods, max_pairs=4, num_keypoints=200, thresholds=(1, 3, 5), progress=False)
    p = res["paired"]
    assert sorted(p) == ["rootsift"] and p["rootsift"]["reference"] == "sift"
    m = res["methods"]
    for k, t in enumerate((1, 3, 5)):
        assert p["rootsift"][f"mma@{t}"]["diff"] == pytest.approx(m["rootsift"]["mma"][k] - m["sift"]["mma"][k])
    assert p["rootsift"]["auc@10"]["diff"] == pytest.approx(m["rootsift"]["pose"]["auc@10"]
                                                            - m["sift"]["pose"]["auc@10"])
    assert p["rootsift"]["auc@10"]["num_pairs"] == res["num_pairs"] == 4
    md = format_markdown(res)
    assert "Against sift on the same pairs" in md and "| method | Δ MMA@1px | Δ MMA@3px | Δ MMA@5px | Δ AUC@10 |" in md
    d = p["rootsift"]["mma@3"]
    assert f"| rootsift | " in md and f"{100 * d['diff']:+.1f} [{100 * d['low']:+.1f}, {100 * d['high']:+.1f}]" in md
    assert "paired" not in evaluate_shards(shards, methods, max_pairs=2, num_keypoints=100, progress=False,
                                           reference=None)
