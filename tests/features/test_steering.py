"""Keypoint-frame steering (capslight.features.steering): the frame assignment's analytic values, the descriptors
batch against one by one, a quarter-turned image matched by steered descriptors, and every way in (CapsMethod,
capslight-eval, capslight-extract) with its errors."""

from __future__ import annotations

import json

import cv2
import h5py
import numpy as np
import pytest
import torch

from capslight import CAPS
from capslight.features.caps_method import CapsMethod
from capslight.features.steering import describe_steered, steer_assign, steering_frames
from capslight.models.caps_net import CAPSNet
from tests.helpers.eval_runs import assert_eval_refuses, assert_extract_refuses, run_eval_variants
from tests.helpers.hpatches_layout import noise_texture, write_sequence

MODEL_CFG = {"backbone": {"name": "resnet18", "weights": None, "coarse_dim": 32, "fine_dim": 32},
             "matching": {"similarity": "correlation", "temperature": 0.1, "window_frac": 0.125,
                          "window_center": "argmax"}, "coarse_to_fine": True, "channels_last": False}


@pytest.fixture(scope="module")
def tiny_net():
    torch.manual_seed(0)
    return CAPSNet.from_config(MODEL_CFG).eval()


def _weights_at(index, weights, n_frames):
    """(N, F) dense weights from steer_assign's (N, 4) index / weights."""
    dense = np.zeros((len(index), n_frames))
    np.add.at(dense, (np.repeat(np.arange(len(index)), 4), index.ravel()), weights.ravel())
    return dense


def test_the_assignment_blends_the_frames_around_each_keypoint():
    fr = steering_frames(8, [1, 0.5], canonical_size=4.0)
    assert fr.angles.tolist() == [0, 45, 90, 135, 180, 225, 270, 315] and fr.scales.tolist() == [0.5, 1.0]
    # frame (r, s) is s * 8 + r, the scales sorted: s = 0 is 0.5, s = 1 is 1
    oris = np.array([0.0, 22.5, 350.0, -10.0, 90.0, 45.0])
    sizes = np.array([4.0, 8.0, 4.0, 4.0, 100.0, 4 * 2 ** 0.5])
    index, weights = steer_assign(oris, sizes, fr)
    np.testing.assert_allclose(weights.sum(1), 1.0)
    dense = _weights_at(index, weights, 16)
    expect = np.zeros((6, 16))
    expect[0, 8 + 0] = 1  # on a bin, at the canonical size: that frame alone
    expect[1, [0, 1]] = 0.5  # half way between two bins, twice the canonical size: half each at scale 0.5
    expect[2, [8 + 7, 8 + 0]] = [1 - 35 / 45, 35 / 45]  # 350 deg: between 315 and 0 (wrapped)
    expect[3] = expect[2]  # -10 is 350
    expect[4, 0 + 2] = 1  # far larger than the canonical size: clamped to the smallest scale
    expect[5, [0 + 1, 8 + 1]] = 0.5  # sqrt(2) times the canonical size: half way between 1 and 0.5 in log
    np.testing.assert_allclose(dense, expect, atol=1e-12)
    # one scale, one bin: weight 1 on frame 0 whatever the keypoint
    idx1, w1 = steer_assign(np.array([123.0]), np.array([2.0]), steering_frames(1))
    np.testing.assert_allclose(_weights_at(idx1, w1, 1), [[1.0]])


def test_a_counter_clockwise_turn_lowers_sift_angles_by_the_turn():
    """The sign steering rests on: similarity_warp's +a (counter-clockwise on screen) lowers OpenCV's SIFT angle of
    the same keypoint by a, so turning by +theta brings a keypoint of angle theta to zero."""
    from capslight.features.frames import similarity_warp, warp_points
    from capslight.keypoints.detectors import detect_cv

    img = noise_texture(200, 240, seed=7)
    kp = detect_cv(img, "sift", 300)
    for turn in (30.0, -60.0):
        warped, m = similarity_warp(img, turn, 1.0)
        kw = detect_cv(warped, "sift", 1000)
        at = warp_points(np.array([k.pt for k in kp]), m)
        d = np.linalg.norm(at[:, None] - np.array([k.pt for k in kw])[None], axis=2)
        same = d.min(1) < 0.5
        assert same.sum() > 50
        delta = np.array([kw[j].angle for j in d.argmin(1)[same]]) - np.array([k.angle for k in kp])[same]
        assert abs(np.median(np.mod(delta + turn + 180.0, 360.0) - 180.0)) < 1.0, np.median(delta)


def test_bad_steering_settings_and_keypoints_are_named():
    for args, culprit in (((0,), r"steer_rotation_bins=0 must be an integer in \[1, 64\]"),
                          ((8, []), r"steer_scales=\[\] must be a non-empty"),
                          ((8, [1, 20]), r"steer_scales=\[1, 20\]"),
                          ((8, None, -1.0), r"steer_canonical_size=-1.0 must be a positive")):
        with pytest.raises(ValueError, match=culprit):
            steering_frames(*args)
    with pytest.raises(ValueError, match="sizes must be positive"):
        steer_assign(np.zeros(2), np.array([1.0, 0.0]), steering_frames(8))
    with pytest.raises(ValueError, match=r"oris_deg \(2,\) and sizes \(3,\)"):
        steer_assign(np.zeros(2), np.ones(3), steering_frames(8))


def test_steered_descriptors_batch_against_one_by_one(tiny_net):
    caps = CAPS(tiny_net, device="cpu")
    img = noise_texture(96, 128, seed=5)
    fr = steering_frames(8, [1, 0.71, 0.5], canonical_size=3.0)
    rng = np.random.default_rng(0)
    xy = rng.uniform([8, 8], [120, 88], (12, 2)).astype(np.float32)
    oris, sizes = rng.uniform(-180, 360, 12), rng.uniform(1.5, 9.0, 12)
    calls = []

    def describe(im, pts):
        calls.append(len(pts))
        return caps.extract(im, keypoints=pts)["descriptors"]

    both = describe_steered(img, xy, oris, sizes, fr, describe)
    assert both.shape == (12, 64) and len(calls) <= 24  # one pass per needed frame, not per keypoint
    np.testing.assert_allclose(np.linalg.norm(both, axis=1), 1.0, atol=1e-5)
    for i in range(12):
        one = describe_steered(img, xy[i:i + 1], oris[i:i + 1], sizes[i:i + 1], fr, describe)
        np.testing.assert_allclose(one[0], both[i], atol=1e-5)
    empty = describe_steered(img, xy[:0], oris[:0], sizes[:0], fr, describe)
    assert empty.shape == (0, 64)


def test_keep_upright_puts_the_upright_blend_beside_the_steered_one_at_no_extra_pass(tiny_net):
    caps = CAPS(tiny_net, device="cpu")
    img = noise_texture(96, 128, seed=6)
    fr = steering_frames(8, [1, 0.71], canonical_size=3.0)
    rng = np.random.default_rng(1)
    xy = rng.uniform([8, 8], [120, 88], (10, 2)).astype(np.float32)
    oris, sizes = rng.uniform(0, 360, 10), rng.uniform(1.5, 6.0, 10)
    calls = []

    def describe(im, pts):
        calls.append(im.shape)
        return caps.extract(im, keypoints=pts)["descriptors"]

    pair = describe_steered(img, xy, oris, sizes, fr, describe, keep_upright=True)
    steered = describe_steered(img, xy, oris, sizes, fr, describe)
    upright = describe_steered(img, xy, np.zeros(10), sizes, fr, describe)
    assert pair.shape == (10, 128)
    np.testing.assert_allclose(np.linalg.norm(pair, axis=1), 1.0, atol=1e-5)
    np.testing.assert_allclose(pair[:, :64] * np.sqrt(2), steered, atol=1e-5)
    np.testing.assert_allclose(pair[:, 64:] * np.sqrt(2), upright, atol=1e-5)
    calls.clear()
    describe_steered(img, xy, oris, sizes, fr, describe, keep_upright=True)
    n_pair = len(calls)
    calls.clear()
    describe_steered(img, xy, oris, sizes, fr, describe)
    assert n_pair <= len(calls) + 2  # the upright frames (turn 0, two scales) at most, each once
    assert describe_steered(img, xy[:0], oris[:0], sizes[:0], fr, describe, keep_upright=True).shape == (0, 128)
    net = CAPS(tiny_net, device="cpu")
    with pytest.raises(ValueError, match=r"steer_keep_upright=True needs steering with turns.*rotation_bins=1"):
        CapsMethod(caps=net, steer_rotation_bins=1, steer_scales=[1, 0.5], steer_keep_upright=True)
    keep = CapsMethod(caps=net, steer_rotation_bins=4, steer_keep_upright=True)
    assert keep.config() != CapsMethod(caps=net, steer_rotation_bins=4).config()  # part of the cache key
    assert keep.extract(img)["descriptors"].shape[1] == 128


def test_steering_matches_a_quarter_turned_image_that_the_plain_descriptor_misses(tiny_net):
    from capslight.features.matcher_registry import match_features

    img = noise_texture(120, 160, seed=3)
    turned = np.ascontiguousarray(np.rot90(img))  # a quarter turn counter-clockwise on screen, 160 x 120
    net = CAPS(tiny_net, device="cpu")
    steered = CapsMethod(caps=net, max_keypoints=200, steer_rotation_bins=4)
    plain = CapsMethod(caps=net, max_keypoints=200)
    assert "steer" in steered.config() and "steer" not in plain.config()

    def correct(method):
        f0, f1 = method.extract(img), method.extract(turned)
        m = match_features(f0, f1).indices
        p0, p1 = f0["keypoints"][m[:, 0]], f1["keypoints"][m[:, 1]]
        # image pixel (x, y) is pixel (y, 159 - x) of the turned image
        ok = np.linalg.norm(np.c_[p0[:, 1], 159 - p0[:, 0]] - p1, axis=1) <= 1.0
        return f0, ok

    f0, ok = correct(steered)
    _, ok_plain = correct(plain)
    assert {"scales", "oris"} <= set(f0)  # the SIFT frames that steered the descriptors are in the features
    assert ok.mean() > 0.6 and ok.sum() > 2 * ok_plain.sum(), (ok.mean(), ok_plain.mean())
    with pytest.raises(ValueError, match="describes its own detector's keypoints only"):
        steered.describe(img, f0["keypoints"][:5])
    with pytest.raises(ValueError, match="detector one of \\('sift', 'orb'\\); got detector='grid'"):
        CapsMethod(caps=net, detector="grid", steer_rotation_bins=8)
    with pytest.raises(ValueError, match="do not combine"):
        CapsMethod(caps=net, steer_rotation_bins=8, frame_rotations_deg=[0, 90])


def test_the_api_steers_as_the_method_does(tiny_net):
    """CAPS(steer=...).extract(image, "sift") is CapsMethod's steered extraction, resize included, bit for bit."""
    img = noise_texture(150, 200, seed=5)
    frames = steering_frames(4, [1, 0.5], canonical_size=5.2)
    api = CAPS(tiny_net, device="cpu", resize=120, steer=frames)
    f = api.extract(img, keypoints="sift", max_keypoints=60)
    method = CapsMethod(caps=CAPS(tiny_net, device="cpu"), resize=120, max_keypoints=60, steer_rotation_bins=4,
                        steer_scales=[1, 0.5], steer_canonical_size=5.2, steer_keep_upright=True)
    want = method.extract(img)
    assert len(f["keypoints"]) == len(want["keypoints"]) > 20
    np.testing.assert_array_equal(f["keypoints"], want["keypoints"])
    np.testing.assert_array_equal(f["descriptors"], want["descriptors"])
    np.testing.assert_array_equal(f["scores"], want["scores"])
    assert f["descriptors"].shape[1] == 2 * 64 and f["image_hw"].tolist() == [150, 200]  # upright half beside
    # a list of images: one steered extraction each
    both = api.extract([img, img], keypoints="sift", max_keypoints=60)
    np.testing.assert_array_equal(both[1]["descriptors"], f["descriptors"])
    # without the upright half: (N, D), the method's steered descriptor alone
    alone = CAPS(tiny_net, device="cpu", resize=120, steer=frames, steer_keep_upright=False)
    np.testing.assert_array_equal(alone.extract(img, keypoints="sift", max_keypoints=60)["descriptors"],
                                  CapsMethod(caps=CAPS(tiny_net, device="cpu"), resize=120, max_keypoints=60,
                                             steer_rotation_bins=4, steer_scales=[1, 0.5],
                                             steer_canonical_size=5.2).extract(img)["descriptors"])
    assert "rotations=8" in repr(CAPS(tiny_net, device="cpu", steer=True).steering)  # make eval-real STEER=1's


def test_the_api_names_what_steering_cannot_do(tiny_net):
    img = noise_texture(96, 128, seed=1)
    api = CAPS(tiny_net, device="cpu", steer=steering_frames(2))
    for kp, expect in ((np.zeros((3, 2), np.float32), "got an array"), (None, "got None"),
                       ("superpoint", "got 'superpoint'")):
        with pytest.raises(ValueError, match=expect):
            api.extract(img, keypoints=kp)
    with pytest.raises(ValueError, match="return_dense / return_scales"):
        api.extract(img, keypoints="sift", return_dense=True)
    with pytest.raises(ValueError, match="steer='yes'"):
        CAPS(tiny_net, device="cpu", steer="yes")
    with pytest.raises(ValueError, match="needs steering with turns"):
        CAPS(tiny_net, device="cpu", steer=steering_frames(1))


def test_make_eval_real_steers_with_the_recommended_grid():
    """The Makefile's STEER=1 arguments are RECOMMENDED_STEERING, what CAPS(steer=True) uses."""
    import re
    from pathlib import Path

    from capslight.features.steering import RECOMMENDED_STEERING

    make = (Path(__file__).parents[2] / "Makefile").read_text()
    steer = make[make.index("STEER_ARGS ="):make.index("EVAL_REAL_ARGS =")]
    assert int(re.search(r"steer_rotation_bins=(\d+)", steer).group(1)) == RECOMMENDED_STEERING["rotation_bins"]
    scales = [float(v) for v in re.search(r"steer_scales=\[([^\]]*)\]", steer).group(1).split(",")]
    assert tuple(scales) == RECOMMENDED_STEERING["scales"]
    assert float(re.search(r"steer_canonical_size=([\d.]+)", steer).group(1)) == RECOMMENDED_STEERING["canonical_size"]
    assert "steer_keep_upright=true" in steer  # CAPS(steer=True)'s default steer_keep_upright=True


def test_eval_and_export_steer_and_name_bad_values(tiny_net, tmp_path, capsys):
    from capslight.features.export import main

    torch.save({"state_dict": {f"net.{k}": v for k, v in tiny_net.state_dict().items()},
                "hyper_parameters": {"cfg": {"model": MODEL_CFG}}}, tmp_path / "m.ckpt")
    root = tmp_path / "hp"
    base_img = noise_texture(120, 160)
    write_sequence(root / "v_turn", base_img, homographies=[
        cv2.getRotationMatrix2D((79.5, 59.5), 30.0 * k, 1.0).tolist() + [[0, 0, 1]] for k in range(1, 6)])
    base = [f"benchmark.root={root}", "method=caps", f"ckpt={tmp_path / 'm.ckpt'}",
            f"cache.dir={tmp_path / 'cache'}", "progress=false", "plots=false", "method.max_keypoints=150"]
    steer = ["method.steer_rotation_bins=12", "method.steer_scales=[1,0.71]", "method.steer_canonical_size=3"]
    runs = run_eval_variants(base, {"plain": [], "steer": steer}, tmp_path)
    results = {name: r["caps"] for name, r in runs.items()}
    assert len(list((tmp_path / "cache" / "hpatches").glob("caps-*"))) == 2  # steering is part of the cache key
    got = json.loads((tmp_path / "steer" / "results.json").read_text())["config"]["method"]
    assert got["steer_rotation_bins"] == 12 and got["steer_scales"] == [1, 0.71]
    # turns of 30-150 degrees: the steered descriptor matches them, the plain one barely
    assert results["steer"]["mma"]["overall"][2] > results["plain"]["mma"]["overall"][2] + 0.2, results
    assert_eval_refuses(base, (
        (["method.steer_rotation_bins=0"], r"method.steer_rotation_bins=0 must be"),
        (["method.steer_scales=[]"], r"method.steer_scales=\[\] must be a non-empty"),
        (["method.steer_rotation_bins=8", "method.detector=grid"], "method.detector one of"),
        (["method.steer_rotation_bins=8", "method.frame_rotations_deg=[0,90]"], "do not combine"),
        (["method.steer_rotation_bins=1", "method.steer_keep_upright=true"],
         "method.steer_keep_upright=true needs steering with turns, method.steer_rotation_bins > 1; got 1")))

    images = tmp_path / "images"
    images.mkdir()
    cv2.imwrite(str(images / "a.png"), base_img)
    cv2.imwrite(str(images / "turned.png"), np.ascontiguousarray(np.rot90(base_img)))
    (tmp_path / "pairs.txt").write_text("a.png turned.png\n")
    ex = [f"images={images}", "method=caps", f"ckpt={tmp_path / 'm.ckpt'}", "max_keypoints=150",
          f"pairs={tmp_path / 'pairs.txt'}"]
    main(ex + [f"output={tmp_path}/f.h5", f"matches={tmp_path}/m.h5", "steer_rotation_bins=4"])
    with h5py.File(tmp_path / "f.h5") as f, h5py.File(tmp_path / "m.h5") as m:
        k0, k1, m0 = f["a.png/keypoints"][()], f["turned.png/keypoints"][()], m["a.png/turned.png/matches0"][()]
        assert f["a.png/descriptors"].shape[1] == len(k0)  # hloc stores (D, N)
        width = f["a.png/descriptors"].shape[0]
    main(ex + [f"output={tmp_path}/f2.h5", "pairs=", "matches=", "steer_rotation_bins=4", "steer_keep_upright=true"])
    with h5py.File(tmp_path / "f2.h5") as f:
        assert f["a.png/descriptors"].shape == (2 * width, len(k0))  # the upright descriptor beside the steered one
    ok = m0 >= 0
    err = np.linalg.norm(np.c_[k0[ok, 1], 159 - k0[ok, 0]] - k1[m0[ok]], axis=1)
    assert ok.sum() > 10 and (err <= 1.0).mean() > 0.6, (ok.sum(), (err <= 1.0).mean())
    assert_extract_refuses([*ex, "steer_rotation_bins=8"], ((["method=sift"], "apply to method=caps, not sift"),
                                                            (["frame_rotations=0,90"], "do not combine"),
                                                            (["matcher=caps_soft"], "matcher=caps_soft")),
                           tmp_path, capsys)
