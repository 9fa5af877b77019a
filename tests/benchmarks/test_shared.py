"""Baselines on the real shared data (../shared/data; skipped, naming the path, when absent)."""

from __future__ import annotations

import pytest

from capslight.benchmarks.cache import PredictionCache
from capslight.benchmarks.homography import evaluate_homography
from capslight.benchmarks.hpatches import evaluate_hpatches
from capslight.features.classical import SiftMethod

pytestmark = pytest.mark.shared_data


def test_sift_mma_and_homography_on_three_sequences(shared_data, tmp_path):
    root = shared_data / "homography"
    sift = SiftMethod(max_keypoints=1000)  # SuperPoint's homography protocol budget; reused for MMA
    with PredictionCache(tmp_path / "sift_cache", "sift1000") as cache:
        mma = evaluate_hpatches(root, sift, cache=cache, progress=False)
        hom = evaluate_homography(root, sift, cache=cache, progress=False)
    assert mma["num_pairs"] == {"overall": 15, "i": 5, "v": 10}
    m = mma["mma"]
    # SIFT on HPatches-like pairs (D2-Net Fig. 4 puts full-HPatches SIFT MMA@3 near 0.5): a sensible range
    assert 0.3 < m["overall"][2] < 0.85
    assert m["i"][2] > m["v"][2]  # leuven (illumination) is much easier than graffiti + boat
    assert all(a <= b + 1e-12 for a, b in zip(m["overall"], m["overall"][1:]))  # MMA grows with threshold
    acc = hom["accuracy"]["overall"]
    assert acc[0] <= acc[1] <= acc[2] and 0.3 < acc[2] <= 1.0
    assert hom["accuracy"]["i"][2] == 1.0  # every leuven pair within 5 px


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["opencv", "poselib"])
def test_sift_pose_auc_on_strecha(shared_data, backend):
    from capslight.benchmarks.datasets import pose_samples
    from capslight.benchmarks.pose import evaluate_pose

    samples = pose_samples(shared_data / "pose")
    assert len(samples) == 55 + 28
    r = evaluate_pose(samples, SiftMethod(max_keypoints=1024), backend=backend, threshold_px=1.0, progress=False)
    g = r["groups"]
    assert g["all"]["auc"][2] > 0.4  # AUC@20 well above zero
    assert g["easy"]["acc_R"][0] > 0.8  # narrow baselines: rotation within 5 degrees


@pytest.mark.slow
def test_sift_sfm_sacre_coeur(shared_data):
    from capslight.benchmarks.sfm import run_sfm

    r = run_sfm(shared_data / "sfm" / "sacre_coeur" / "images", SiftMethod(max_keypoints=2048), progress=False)
    assert r["registered_images"] >= 8
    assert r["points3D"] > 100 and 0 < r["mean_reprojection_error"] < 2.0 and r["mean_track_length"] > 2
