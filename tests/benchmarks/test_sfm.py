"""The SfM benchmark over several COLMAP seeds and under a time cap (capslight.benchmarks.sfm), on a real
pycolmap reconstruction of views rendered by the embedded generator."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from capslight.benchmarks.sfm import Sfm, run_sfm
from capslight.features.classical import SiftMethod

STATS = ("registered_images", "points3D", "observations", "mean_track_length", "mean_reprojection_error")


@pytest.fixture(scope="module")
def views(tmp_path_factory):
    """Six overlapping 240x320 views of one synthetic scene (narrow baselines around a first camera)."""
    from capslight.data.synth import SPLIT_PHOTOS, render_view, sample_camera, sample_scene

    rng = np.random.default_rng(3)
    scene = sample_scene(rng, SPLIT_PHOTOS["test"])
    out = tmp_path_factory.mktemp("sfm_views")
    K, T, near = sample_camera(rng, scene, (240, 320))
    for i in range(6):
        if i:
            K, T, _ = sample_camera(rng, scene, (240, 320), near=near)
        image, _ = render_view(scene, K, T, (240, 320))
        cv2.imwrite(str(out / f"{i}.png"), (image[..., ::-1] * 255).round().astype(np.uint8))
    return out


def test_every_seed_is_the_single_seed_run_at_that_seed(views, tmp_path):
    """Batch against loop: num_seeds=3 from seed 0 gives, seed by seed, what a run at that one seed gives (each
    seed maps its own copy of the same matches), the top level is seed 0's, and the mean is over the three."""
    method = SiftMethod(max_keypoints=500)
    many = run_sfm(views, method, work_dir=tmp_path / "many", seed=0, num_seeds=3, progress=False)
    assert [s["seed"] for s in many["seeds"]] == [0, 1, 2] and many["seed"] == 0
    for s in many["seeds"]:
        one = run_sfm(views, method, work_dir=tmp_path / f"one{s['seed']}", seed=s["seed"], progress=False)
        assert [one[k] for k in STATS] == pytest.approx([s[k] for k in STATS]), s["seed"]
        assert "seeds" not in one and "over_seeds" not in one
    assert [many[k] for k in STATS] == [many["seeds"][0][k] for k in STATS]
    assert many["registered_images"] >= 3  # a real multi-view model
    o = many["over_seeds"]
    assert o["registered_images_mean"] == pytest.approx(np.mean([s["registered_images"] for s in many["seeds"]]))
    assert o["points3D_mean"] == pytest.approx(np.mean([s["points3D"] for s in many["seeds"]]))
    assert o["runs_all_registered"] == sum(s["registered_images"] == 6 for s in many["seeds"]) and o["num_seeds"] == 3
    assert len({s["points3D"] for s in many["seeds"]}) > 1  # the seeds do reach COLMAP (measured: 405, 452, 459)
    table = Sfm().table({"sift": many})
    assert "#registered, seeds 0-2: mean (each)" in table
    each = ", ".join(str(s["registered_images"]) for s in many["seeds"])
    assert f"{o['registered_images_mean']:.1f} ({each})" in table
    assert (tmp_path / "many" / "seed2" / "sparse").is_dir() and (tmp_path / "many" / "matches.db").is_file()


def test_a_time_cap_that_is_not_reached_changes_nothing(views, tmp_path):
    method = SiftMethod(max_keypoints=500)
    free = run_sfm(views, method, work_dir=tmp_path / "free", progress=False)
    capped = run_sfm(views, method, work_dir=tmp_path / "capped", max_runtime_s=60, progress=False)
    assert [capped[k] for k in STATS] == pytest.approx([free[k] for k in STATS])
    assert capped["time_limited"] is False and 0 < capped["mapping_s"] < 60
    limited = {**capped, "time_limited": True}
    assert "Cut short by benchmark.max_runtime_s" in Sfm().table({"sift": limited})
    assert "Cut short" not in Sfm().table({"sift": capped})


def test_bad_seed_counts_and_caps_are_named(views):
    method = SiftMethod(max_keypoints=50)
    with pytest.raises(ValueError, match="benchmark.num_seeds=0 must be >= 1"):
        run_sfm(views, method, num_seeds=0)
    with pytest.raises(ValueError, match="benchmark.num_seeds=3 needs a benchmark.seed to count from"):
        run_sfm(views, method, seed=None, num_seeds=3)
    for bad in (0, 0.5):
        with pytest.raises(ValueError, match=f"benchmark.max_runtime_s={bad} must be a whole number of seconds"):
            run_sfm(views, method, max_runtime_s=bad)


def test_the_eval_config_reaches_the_benchmark(views, tmp_path):
    """capslight-eval benchmark=sfm benchmark.num_seeds=2: the typed config carries both keys, a misspelt one fails."""
    from hydra import compose, initialize_config_dir
    from omegaconf import open_dict

    from capslight.benchmarks.cli import CONF_DIR, run_eval

    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=["benchmark=sfm", f"benchmark.root={views}", "method=sift",
                                         "method.max_keypoints=500", "benchmark.num_seeds=2",
                                         "benchmark.max_runtime_s=60", "plots=false", "progress=false",
                                         "cache.enabled=false"])
        with pytest.raises(Exception, match="num_seed"):
            compose("eval", overrides=["benchmark=sfm", "benchmark.num_seed=2"])
    with open_dict(cfg):
        cfg.output_dir = str(tmp_path / "out")
    res = run_eval(cfg)["sift"]
    assert [s["seed"] for s in res["seeds"]] == [0, 1] and res["time_limited"] is False
    assert "#registered, seeds 0-1" in (tmp_path / "out" / "results.md").read_text()
