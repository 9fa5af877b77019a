"""The paired bootstrap of two methods' difference on the same pairs (capslight.benchmarks.paired)."""

from __future__ import annotations

import numpy as np
import pytest

from capslight.benchmarks.metrics import pose_auc
from capslight.benchmarks.paired import MIN_UNITS, paired_bootstrap, paired_differences, paired_table
from tests.helpers.hpatches_layout import noise_texture, write_sequence
from tests.helpers.shards import distinct_images


def _auc10(e):
    return pose_auc(e, (10.0,))[0]


def _run_eval(overrides: list[str], out) -> dict:
    """capslight-eval's run on a composed config (the real Hydra config, no plots, no cache), into ``out``."""
    from hydra import compose, initialize_config_dir
    from omegaconf import open_dict

    from capslight.benchmarks.cli import CONF_DIR, run_eval

    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=overrides + ["plots=false", "progress=false", "cache.enabled=false"])
    with open_dict(cfg):
        cfg.output_dir = str(out)
    return run_eval(cfg)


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


def test_a_scene_of_one_pair_each_is_the_pair_bootstrap():
    """Batch against loop: with every pair its own group (labels in pair order), the cluster bootstrap draws the
    same resamples as the pair bootstrap; the vectorised mean matches the loop under groups too."""
    rng = np.random.default_rng(8)
    a, b = rng.uniform(0, 1, 40), rng.uniform(0, 1, 40)
    one = paired_bootstrap(a, b, num_resamples=300, seed=3)
    grouped = paired_bootstrap(a, b, groups=np.arange(40), num_resamples=300, seed=3)
    assert {k: grouped[k] for k in one if k != "num_groups"} == pytest.approx({k: one[k] for k in one
                                                                              if k != "num_groups"})
    assert one["num_groups"] is None and grouped["num_groups"] == 40
    labels = np.repeat(np.arange(8), 5)
    fast = paired_bootstrap(a, b, groups=labels, num_resamples=300, seed=3)
    loop = paired_bootstrap(a, b, lambda x: float(np.mean(x)), groups=labels, num_resamples=300, seed=3)
    for k in ("diff", "low", "high", "std", "p_ge_0"):
        assert fast[k] == pytest.approx(loop[k], abs=1e-12), k


def test_scenes_drawn_whole_show_the_spread_that_pairs_drawn_one_by_one_hide():
    """Analytic value: 10 scenes of 10 pairs whose difference is the scene's (the pairs of a scene agree): the
    spread of the mean difference is that of 10 draws, sd / sqrt(10), not of 100; a shift shared by every pair
    still has none."""
    rng = np.random.default_rng(9)
    per_scene = rng.normal(0.0, 1.0, 10)
    labels = np.repeat([f"s{k}" for k in range(10)], 10)
    b = rng.uniform(0, 1, 100)
    a = b + np.repeat(per_scene, 10)
    scenes = paired_bootstrap(a, b, groups=labels, num_resamples=4000)
    pairs = paired_bootstrap(a, b, num_resamples=4000)
    assert scenes["std"] == pytest.approx(np.std(per_scene) / np.sqrt(10), rel=0.15)
    assert scenes["std"] > 2.5 * pairs["std"] and scenes["num_groups"] == 10
    shifted = paired_bootstrap(b + 0.2, b, groups=labels)
    assert shifted["low"] == pytest.approx(0.2) and shifted["high"] == pytest.approx(0.2)


def test_too_few_units_give_the_difference_without_an_interval():
    """Below MIN_UNITS resampling units (groups, or pairs without groups) there is no interval, only the difference;
    from MIN_UNITS on there is one (k units have C(2k-1, k) distinct resamples: 35 for 4, 126 for 5)."""
    rng = np.random.default_rng(10)
    a, b = rng.uniform(0, 1, 40), rng.uniform(0, 1, 40)
    few = paired_bootstrap(a, b, groups=np.repeat(np.arange(MIN_UNITS - 1), 10))
    assert few["diff"] == pytest.approx(np.mean(a) - np.mean(b)) and few["num_groups"] == MIN_UNITS - 1
    assert (few["low"], few["high"], few["std"], few["p_ge_0"]) == (None, None, None, None)
    assert paired_bootstrap(a[:4], b[:4])["low"] is None  # four pairs drawn one by one: as few
    labels = np.repeat(np.arange(MIN_UNITS), 8)
    enough = paired_bootstrap(a, b, groups=labels, num_resamples=20000)
    assert enough["low"] < enough["diff"] < enough["high"] and enough["num_groups"] == MIN_UNITS


def test_the_table_shows_intervals_only_where_there_are_enough_units():
    rng = np.random.default_rng(11)
    a, b = rng.uniform(0, 1, 30), rng.uniform(0, 1, 30)
    with_ci = {"m": {"reference": "sift", "mma@3": paired_bootstrap(a, b, groups=np.repeat(np.arange(6), 5))}}
    lines = paired_table(with_ci, {"mma@3": "Δ MMA@3"}, group="sequence", where=", viewpoint sequences (v_)")
    d = with_ci["m"]["mma@3"]
    assert lines[1].startswith("Against sift on the same pairs, viewpoint sequences (v_): the difference in points, "
                               "and its 95% interval from 2000 paired bootstrap resamples of the 6 sequences (30 pairs;"
                               " a sequence's pairs are drawn together)")
    assert lines[-1] == f"| m | {100 * d['diff']:+.1f} [{100 * d['low']:+.1f}, {100 * d['high']:+.1f}] |"
    one = {"m": {"reference": "sift", "mma@3": paired_bootstrap(a[:5], b[:5], groups=["s"] * 5)}}
    lines = paired_table(one, {"mma@3": "Δ MMA@3"}, group="sequence")
    assert "without an interval: 1 sequence (5 pairs) is too few to resample (an interval needs at least 5 " \
           "sequences), so the difference holds for these pairs only." in lines[1]
    assert lines[-1] == f"| m | {100 * (a[:5].mean() - b[:5].mean()):+.1f} |"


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
    with pytest.raises(ValueError, match="got 2 group labels for 3 pairs"):
        paired_bootstrap([1.0, 2.0, 3.0], [1.0, 2.0, 3.0], groups=["a", "b"])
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
    from capslight.data.shards import ShardReader

    r = ShardReader(shards[0])
    scenes = [f"{shards[0].name}:{r.pair(i)['scene']}" for i in range(4)]
    assert res["per_pair"]["scene"] == scenes and res["per_pair"]["pair"] == [f"{shards[0].name}:{i}" for i in range(4)]
    assert p["rootsift"]["auc@10"]["num_groups"] == len(set(scenes))  # a scene's pairs are drawn together
    pp = res["per_pair"]["methods"]
    assert np.mean(pp["sift"]["mma"], axis=0) == pytest.approx(m["sift"]["mma"], abs=1e-4)
    errs = [np.inf if e is None else e for e in pp["sift"]["pose_error_deg"]]
    assert pose_auc(errs, (10.0,))[0] == pytest.approx(m["sift"]["pose"]["auc@10"], abs=1e-4)
    md = format_markdown(res)
    assert "Against sift on the same pairs" in md and "| method | Δ MMA@1px | Δ MMA@3px | Δ MMA@5px | Δ AUC@10 |" in md
    # these 4 pairs are fewer scenes than an interval needs: the differences come alone, and the lead-in says why
    assert len(set(scenes)) < MIN_UNITS
    assert (f"without an interval: {len(set(scenes))} scene{'s' * (len(set(scenes)) != 1)} (4 pairs) "
            f"{'is' if len(set(scenes)) == 1 else 'are'} too few to resample") in md
    d = p["rootsift"]["mma@3"]
    assert d["low"] is None and d["high"] is None and d["p_ge_0"] is None
    assert f"| rootsift | {100 * p['rootsift']['mma@1']['diff']:+.1f} | {100 * d['diff']:+.1f} |" in md
    assert "paired" not in evaluate_shards(shards, methods, max_pairs=2, num_keypoints=100, progress=False,
                                           reference=None)


def test_the_pose_benchmark_reports_each_method_against_sift(tiny_synth, tmp_path):
    """capslight-eval benchmark=pose with two methods (real config, real RANSAC): each non-SIFT method's result has
    its AUC differences from SIFT on the same pairs, equal to the difference of the two AUCs, and the table shows
    them; pairs that do not line up are refused."""
    from capslight.benchmarks.pose import compare_with_reference

    res = _run_eval(["benchmark=pose", f"benchmark.root={tiny_synth / 'test'}", "methods=[rootsift,sift]",
                     "benchmark.max_keypoints=300", "benchmark.max_pairs=6"], tmp_path / "out")
    assert "paired" not in res["sift"]
    p = res["rootsift"]["paired"]
    assert p["reference"] == "sift" and sorted(p) == ["auc@10", "auc@20", "auc@5", "reference"]
    for k, t in enumerate((5, 10, 20)):
        d = res["rootsift"]["groups"]["all"]["auc"][k] - res["sift"]["groups"]["all"]["auc"][k]
        assert p[f"auc@{t}"]["diff"] == pytest.approx(d) and p[f"auc@{t}"]["num_pairs"] == 6
    md = (tmp_path / "out" / "results.md").read_text()
    assert "Against sift on the same pairs" in md and "| method | Δ AUC@5 | Δ AUC@10 | Δ AUC@20 |" in md
    shifted = {"sift": res["sift"], "rootsift": {**res["rootsift"], "per_pair": res["rootsift"]["per_pair"][1:]
                                                 + res["rootsift"]["per_pair"][:1]}}
    with pytest.raises(ValueError, match="'rootsift' and 'sift' were scored on different pairs"):
        compare_with_reference(shifted)
    assert compare_with_reference({"sift": res["sift"]}) == {"sift": res["sift"]}


@pytest.fixture(scope="module")
def hpatches_seven(tmp_path_factory):
    """Seven HPatches-layout sequences of 120x160 multi-scale noise textures: two i_ (gain and offset changes) and
    five v_ (rotation, shift and a little perspective), each with its own texture and homographies."""
    root = tmp_path_factory.mktemp("hp7")
    names = ["i_a", "i_b"] + [f"v_{c}" for c in "abcde"]
    for n, name in enumerate(names):
        base = noise_texture(120, 160, seed=100 + n)
        if name.startswith("i_"):
            write_sequence(root / name, base, gains=[(1 - 0.1 * k, 6 * k) for k in range(2, 7)])
            continue
        hs = []
        for k in range(2, 7):
            a = np.radians((2 + n) * k)
            hs.append(np.array([[np.cos(a), -np.sin(a), 3.0 * k], [np.sin(a), np.cos(a), -1.5 * k],
                                [2e-4 * k * (n - 4), 1e-4 * k, 1.0]]))
        write_sequence(root / name, base, homographies=hs)
    return root


def test_the_hpatches_benchmark_reports_each_method_against_sift_split_by_split(hpatches_seven, tmp_path):
    """capslight-eval benchmark=hpatches with two methods (real config, real OpenCV SIFT): each non-SIFT method has
    its MMA differences from SIFT per split, equal to the difference of the split's MMAs; the five v_ sequences get
    an interval, the two i_ ones the difference alone; the table shows both; pairs that do not line up are refused."""
    from capslight.benchmarks.hpatches import compare_mma_with_reference

    res = _run_eval(["benchmark=hpatches", f"benchmark.root={hpatches_seven}", "methods=[rootsift,sift]"],
                    tmp_path / "out")
    assert "paired" not in res["sift"]
    p = res["rootsift"]["paired"]
    assert sorted(p) == ["i", "overall", "v"]
    ths = res["sift"]["thresholds"]
    for split in p:
        assert p[split]["reference"] == "sift" and sorted(k for k in p[split] if k != "reference") == sorted(
            f"mma@{t:g}" for t in ths)
        for k, t in enumerate(ths):
            assert p[split][f"mma@{t:g}"]["diff"] == pytest.approx(res["rootsift"]["mma"][split][k]
                                                                   - res["sift"]["mma"][split][k])
    assert (p["overall"]["mma@3"]["num_groups"], p["v"]["mma@3"]["num_groups"], p["i"]["mma@3"]["num_groups"]) == (
        7, 5, 2)
    assert p["v"]["mma@3"]["num_pairs"] == 25 and p["v"]["mma@3"]["low"] is not None
    assert p["i"]["mma@3"]["low"] is None
    md = (tmp_path / "out" / "results.md").read_text()
    assert "| method | Δ MMA@1 | Δ MMA@3 | Δ MMA@5 |" in md
    assert ("Against sift on the same pairs, viewpoint sequences (v_): the difference in points, and its 95% interval "
            "from 2000 paired bootstrap resamples of the 5 sequences (25 pairs; a sequence's pairs are drawn "
            "together)") in md
    assert ("Against sift on the same pairs, illumination sequences (i_): the difference in points, without an "
            "interval: 2 sequences (10 pairs) are too few to resample") in md
    d = p["v"]["mma@3"]
    assert f"{100 * d['diff']:+.1f} [{100 * d['low']:+.1f}, {100 * d['high']:+.1f}]" in md
    rolled = {"sift": res["sift"], "rootsift": {**res["rootsift"], "per_pair": res["rootsift"]["per_pair"][1:]
                                                + res["rootsift"]["per_pair"][:1]}}
    with pytest.raises(ValueError, match="'rootsift' and 'sift' were scored on different pairs or thresholds"):
        compare_mma_with_reference(rolled)
    assert compare_mma_with_reference({"sift": res["sift"]}) == {"sift": res["sift"]}


class _Counting:
    """A method that delegates to another and counts its describe calls (a real SIFT underneath)."""

    def __init__(self, inner, wrong_count: bool = False):
        self.inner, self.calls, self.wrong_count = inner, 0, wrong_count
        self.name = "counting"

    def describe(self, image, keypoints):
        self.calls += 1
        d = self.inner.describe(image, keypoints)
        return d[:-1] if self.wrong_count else d


def test_the_shard_evaluation_describes_each_image_once_with_the_results_of_describing_it_per_pair(tiny_synth,
                                                                                                  monkeypatch):
    """Batch against loop: an image in several pairs of its scene is described once, and the results equal those
    of describing both images of every pair again; a method that returns the wrong number of descriptors is named
    with the shard and image."""
    from capslight.benchmarks import shard_pairs
    from capslight.features.classical import RootSiftMethod, SiftMethod

    shards = sorted((tiny_synth / "test").glob("*.h5"))
    images = distinct_images(shards[0], 6)
    assert len(images) < 12  # the fixture's pairs share images, or this test shows nothing
    counting = _Counting(SiftMethod())
    once = shard_pairs.evaluate_shards(shards, {"sift": SiftMethod(), "counting": counting,
                                                "rootsift": RootSiftMethod()},
                                       max_pairs=6, num_keypoints=200, progress=False)
    assert counting.calls == len(images)
    features = shard_pairs._image_features
    monkeypatch.setattr(shard_pairs, "_image_features",
                        lambda described, *a: (described.clear(), features(described, *a))[1])
    again = _Counting(SiftMethod())
    per_pair = shard_pairs.evaluate_shards(shards, {"sift": SiftMethod(), "counting": again,
                                                    "rootsift": RootSiftMethod()},
                                           max_pairs=6, num_keypoints=200, progress=False)
    assert again.calls == 12
    assert per_pair["per_pair"] == once["per_pair"] and per_pair["flat"] == once["flat"]
    monkeypatch.undo()
    with pytest.raises(ValueError, match=rf"method 'bad' returned 199 descriptors for 200 keypoints of "
                                         rf"{shards[0].name} image \d+"):
        shard_pairs.evaluate_shards(shards, {"bad": _Counting(SiftMethod(), wrong_count=True)}, max_pairs=1,
                                    num_keypoints=200, progress=False)
