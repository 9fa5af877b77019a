"""matcher=caps_soft: CAPS's coarse-to-fine soft matching at test time, with sigma (randomly initialised tiny nets)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from capslight import CAPS
from capslight.benchmarks.sfm import merge_point_matches
from capslight.features.caps import DenseMaps
from capslight.features.caps_method import CapsMethod
from capslight.features.matcher_registry import match_features, match_points, pair_match_array
from capslight.features.nearest_neighbours import PointMatches
from capslight.features.soft_matching import caps_soft_match, nearest_points, select_soft_matches
from capslight.models.caps_net import CAPSNet
from tests.features.test_caps import MODEL_CFG
from tests.helpers.hpatches_layout import noise_texture


@pytest.fixture(scope="module")
def tiny_net():
    torch.manual_seed(0)
    return CAPSNet.from_config(MODEL_CFG).eval()


def _feats(net, seed, hw=(96, 128), b=1):
    torch.manual_seed(seed)
    with torch.no_grad():
        return net.features(torch.randn(b, 3, *hw))


# ------------------------------------------------------------------------------------------------ the network's half
@pytest.mark.parametrize("c2f", [True, False])
def test_soft_match_features_is_the_training_forward_and_batches_like_a_loop(c2f):
    torch.manual_seed(0)
    net = CAPSNet.from_config({**MODEL_CFG, "coarse_to_fine": c2f}).eval()
    f0, f1 = _feats(net, 1, b=2), _feats(net, 2, b=2)
    q = torch.rand(2, 9, 2) * torch.tensor([127.0, 95.0])
    with torch.no_grad():
        soft = net.soft_match_features(f0, f1, q)
        train = net.forward_from_features(f0, f1, q)
    assert soft["xy1"].shape == (2, 9, 2) and soft["std1"].shape == soft["var1"].shape == (2, 9)
    torch.testing.assert_close(soft["xy1"], train["xy1_f"])
    torch.testing.assert_close(soft["std1"], train["std1_f"])
    torch.testing.assert_close(soft["std1"], soft["var1"].sqrt())  # std_mode total_px
    if c2f:
        torch.testing.assert_close(soft["xy1_c"], train["xy1_c"])
    for i in range(2):  # batch against loop
        with torch.no_grad():
            one = net.soft_match_features({k: v[i:i + 1] for k, v in f0.items()},
                                          {k: v[i:i + 1] for k, v in f1.items()}, q[i:i + 1])
        torch.testing.assert_close(one["xy1"][0], soft["xy1"][i])
        torch.testing.assert_close(one["var1"][0], soft["var1"][i])


def test_a_test_time_temperature_is_the_network_at_that_temperature(tiny_net):
    f0, f1 = _feats(tiny_net, 1), _feats(tiny_net, 2)
    q = torch.rand(1, 5, 2) * torch.tensor([127.0, 95.0])
    hot = CAPSNet.from_config({**MODEL_CFG, "matching": {**MODEL_CFG["matching"], "temperature": 0.03}}).eval()
    hot.load_state_dict(tiny_net.state_dict())
    with torch.no_grad():
        a = tiny_net.soft_match_features(f0, f1, q, temperature=0.03)
        b = hot.soft_match_features(f0, f1, q)
        c = tiny_net.soft_match_features(f0, f1, q)
    torch.testing.assert_close(a["xy1"], b["xy1"])
    torch.testing.assert_close(a["var1"], b["var1"])
    assert tiny_net.matcher.temperature == 0.1 and not torch.allclose(a["var1"], c["var1"])
    with pytest.raises(ValueError, match="temperature"):
        tiny_net.soft_match_features(f0, f1, q, temperature=0.0)
    caps = CAPS(tiny_net, device="cpu")
    m0 = DenseMaps(f0, (96, 128), (1.0, 1.0), (96, 128))
    m1 = DenseMaps(f1, (96, 128), (1.0, 1.0), (96, 128))
    r = caps.soft_match(m0, m1, q[0].numpy(), temperature_factor=0.3)
    np.testing.assert_allclose(r["sigma"] ** 2, a["var1"][0].numpy(), rtol=1e-4)


def _two_peak_maps():
    """A 128x128 image pair whose analytic soft match is known: the query's descriptor e0 sits at two fine cells of
    image 1, (row 5, col 6) and (row 5, col 8) (pixel centres (25.5, 21.5) and (33.5, 21.5)), inside the fine window
    at the coarse peak (coarse cell (1, 2), centre (39.5, 23.5)); every other cell is orthogonal to it."""
    e0, e1 = torch.eye(4)[0], torch.eye(4)[1]
    fine0 = e0[None, :, None, None].expand(1, 4, 32, 32).clone()
    fine1 = torch.zeros(1, 4, 32, 32)
    fine1[0, :, 5, 6] = fine1[0, :, 5, 8] = e0
    coarse0 = e0[None, :, None, None].expand(1, 4, 8, 8).clone()
    coarse1 = e1[None, :, None, None].expand(1, 4, 8, 8).clone()
    coarse1[0, :, 1, 2] = e0
    return {"coarse": coarse0, "fine": fine0}, {"coarse": coarse1, "fine": fine1}


def test_soft_match_of_two_equal_peaks_is_their_midpoint_with_half_their_distance_as_sigma():
    cfg = {**MODEL_CFG, "backbone": {**MODEL_CFG["backbone"], "coarse_dim": 4, "fine_dim": 4},
           "matching": {**MODEL_CFG["matching"], "temperature": 0.01, "window_frac": 0.25}}
    net = CAPSNet.from_config(cfg).eval()
    f0, f1 = _two_peak_maps()
    q = torch.tensor([[[60.0, 70.0], [3.0, 100.0]]])
    out = net.soft_match_features(f0, f1, q)
    torch.testing.assert_close(out["center1_f"], torch.tensor([[[39.5, 23.5]] * 2]))
    # two points 8 px apart with probability 1/2 each (the others weigh e^-100): mean between, variance (8 / 2)^2
    torch.testing.assert_close(out["xy1"], torch.tensor([[[29.5, 21.5]] * 2]))
    torch.testing.assert_close(out["var1"], torch.tensor([[16.0, 16.0]]), atol=1e-4, rtol=0)
    # CAPS.soft_match in the given images' pixels: image 1 was shrunk by 1/2 for the network (and image 0 by 1/4)
    caps = CAPS(net, device="cpu")
    m0 = DenseMaps(f0, (128, 128), (0.25, 0.25), (512, 512))
    m1 = DenseMaps(f1, (128, 128), (0.5, 0.5), (256, 256))
    r = caps.soft_match(m0, m1, np.array([[241.5, 281.5]], np.float32))  # (60, 70) in the network's pixels
    np.testing.assert_allclose(r["xy1"], [[59.5, 43.5]], atol=1e-4)  # (x + 0.5) / 0.5 - 0.5
    np.testing.assert_allclose(r["sigma"], [8.0], atol=1e-4)  # 4 network px = 8 given px
    assert r["inside"].tolist() == [True]


def test_the_soft_match_is_differentiable_in_the_maps_float64():
    # gradcheck of the whole coarse-to-fine path (the window's placement is piecewise constant, off the gradient)
    cfg = {**MODEL_CFG, "backbone": {**MODEL_CFG["backbone"], "coarse_dim": 4, "fine_dim": 4}}
    net = CAPSNet.from_config(cfg).double().eval()
    f0, f1 = _two_peak_maps()
    f0 = {k: (v + 0.1 * torch.randn_like(v)).double() for k, v in f0.items()}
    fine1 = (f1["fine"] + 0.1 * torch.randn_like(f1["fine"])).double().requires_grad_()
    q = torch.tensor([[[60.0, 70.0]]], dtype=torch.float64)

    def fn(fine):
        out = net.soft_match_features(f0, {"coarse": f1["coarse"].double(), "fine": fine}, q)
        return out["xy1"], out["var1"]

    assert torch.autograd.gradcheck(fn, (fine1,), eps=1e-6, atol=1e-5)


# ------------------------------------------------------------------------------------------------ filters
def test_sigma_cycle_and_top_k_filters_by_hand():
    sigma = np.array([3.0, 1.0, 5.0, 2.0, 1.0, np.nan])
    cyc = np.array([0.5, 9.0, 0.1, 1.0, np.nan, 0.0])
    valid = np.array([True, True, True, True, True, True])
    assert select_soft_matches(sigma).tolist() == [0, 1, 2, 3, 4]  # a NaN sigma never passes
    assert select_soft_matches(sigma, sigma_max=2.0).tolist() == [1, 3, 4]
    assert select_soft_matches(sigma, cycle_error=cyc, cycle_px=1.0).tolist() == [0, 2, 3]  # NaN fails, <= passes
    assert select_soft_matches(sigma, top_k=2).tolist() == [1, 4]  # ties: the lower index first
    assert select_soft_matches(sigma, cycle_error=cyc, cycle_px=1.0, top_k=2).tolist() == [0, 3]
    assert select_soft_matches(sigma, valid=~np.eye(6, dtype=bool)[1] & valid, top_k=1).tolist() == [4]
    for kw, key in (({"sigma_max": 0.0}, "sigma_max"), ({"top_k": 0}, "top_k"), ({"cycle_px": -1.0}, "cycle_px"),
                    ({"top_k": 2.5}, "top_k")):
        with pytest.raises(ValueError, match=key):
            select_soft_matches(sigma, cycle_error=cyc, **kw)
    with pytest.raises(ValueError, match="cycle_error"):
        select_soft_matches(sigma, cycle_px=1.0)


def test_nearest_points_by_hand_and_chunked():
    pts = np.array([[0.0, 0.0], [10.0, 0.0]])
    idx, dist = nearest_points(np.array([[1.0, 1.0], [9.0, 0.0], [5.0, 0.0]]), pts, chunk=2)
    assert idx.tolist() == [0, 1, 0]  # a tie: the first
    np.testing.assert_allclose(dist, [np.sqrt(2), 1.0, 5.0])
    idx, dist = nearest_points(np.zeros((2, 2)), np.zeros((0, 2)))
    assert idx.tolist() == [-1, -1] and np.isinf(dist).all()


def test_caps_soft_match_chunks_like_one_call_and_the_cycle_check_filters(tiny_net):
    caps = CAPS(tiny_net, device="cpu")
    im0, im1 = noise_texture(96, 128, seed=1), noise_texture(96, 128, seed=2)
    m0, m1 = caps.dense_maps(im0), caps.dense_maps(im1)
    kp = np.random.default_rng(0).random((40, 2)).astype(np.float32) * [127, 95]
    a = caps_soft_match(caps, m0, m1, kp, cycle_px=None)
    b = caps_soft_match(caps, m0, m1, kp, cycle_px=None, chunk=7)
    np.testing.assert_array_equal(a.query, b.query)
    np.testing.assert_allclose(a.xy1, b.xy1, atol=1e-4)
    np.testing.assert_allclose(a.sigma, b.sigma, atol=1e-4)
    assert np.isnan(a.cycle_error).all()
    loose = caps_soft_match(caps, m0, m1, kp, cycle_px=1e6)
    np.testing.assert_array_equal(loose.query, a.query)  # every prediction's backward search ran
    # the cycle error is the backward prediction's distance to the query, by a second, independent call
    back = caps.soft_match(m1, m0, np.clip(loose.xy1, -0.5, [127.5, 95.5]))
    np.testing.assert_allclose(loose.cycle_error, np.linalg.norm(back["xy1"] - kp[loose.query], axis=1), atol=1e-4)
    thr = float(np.median(loose.cycle_error))
    tight = caps_soft_match(caps, m0, m1, kp, cycle_px=thr, top_k=5)
    assert len(tight) <= 5 and (tight.cycle_error <= thr).all()
    assert set(tight.query) <= set(loose.query[loose.cycle_error <= thr])
    # the same image both ways matches each keypoint near itself
    same = caps_soft_match(caps, m0, m0, kp, cycle_px=None)
    assert np.median(np.linalg.norm(same.xy1 - kp[same.query], axis=1)) < 8


# ------------------------------------------------------------------------------------------------ the matcher
def test_matcher_caps_soft_returns_point_matches_and_names_what_is_missing(tiny_net):
    method = CapsMethod(caps=CAPS(tiny_net, device="cpu"), max_keypoints=100, resize=96)
    im0, im1 = noise_texture(120, 160, seed=1), noise_texture(120, 160, seed=2)
    f0, f1 = method.extract(im0), method.extract(im1)
    calls = []
    m = match_features(f0, f1, {"name": "caps_soft", "cycle_px": None}, method,
                       images=(im0, lambda: calls.append(1) or im1))
    assert isinstance(m, PointMatches) and calls == [1]
    assert len(m) > 0 and m.xy1.dtype == np.float32 and (m.sigma > 0).all()
    assert (m.xy1 >= -0.5).all() and (m.xy1[:, 0] <= 159.5).all() and (m.xy1[:, 1] <= 119.5).all()
    # resize: the network saw 96x72; the matches are in the given 160x120 pixels (sigma too, by 1 / 0.6)
    net_maps = method.dense_maps(im1)
    assert net_maps.hw == (72, 96) and net_maps.image_hw == (120, 160)
    assert method.dense_maps(im1) is net_maps  # remembered by content
    arr = pair_match_array(f0, f1, {"name": "caps_soft", "cycle_px": None}, method, images=(im0, im1))
    xy0, xy1, sigma = match_points(arr, f0, f1)
    np.testing.assert_allclose(xy0, f0["keypoints"][m.query])
    np.testing.assert_allclose(xy1, m.xy1)
    np.testing.assert_allclose(sigma, m.sigma)
    snapped = match_features(f0, f1, {"name": "caps_soft", "cycle_px": None, "snap_px": 3.0}, method,
                             images=(im0, im1))  # onto image 1's keypoints: index matches with sigma as distance
    assert snapped.indices.shape[1] == 2 and len(snapped) <= len(m)
    near = np.linalg.norm(f1["keypoints"][snapped.indices[:, 1]][:, None] - m.xy1[None], axis=-1).min(1)
    assert (near <= 3.0 + 1e-4).all() and len(np.unique(snapped.indices[:, 1])) == len(snapped)
    with pytest.raises(ValueError, match="matcher.snap_px"):
        match_features(f0, f1, {"name": "caps_soft", "snap_px": 0.0}, method, images=(im0, im1))
    idx = pair_match_array(f0, f1, {"name": "mnn"}, method)  # index matches keep their (M, 2) form
    assert idx.dtype == np.int64 and match_points(idx, f0, f1)[2] is None
    with pytest.raises(ValueError, match="images=.image0, image1."):
        match_features(f0, f1, {"name": "caps_soft"}, method)
    with pytest.raises(ValueError, match="method caps"):
        from capslight.features.classical import SiftMethod

        match_features(f0, f1, {"name": "caps_soft"}, SiftMethod(), images=(im0, im1))
    with pytest.raises(ValueError, match="matcher.sigma_max"):
        match_features(f0, f1, {"name": "caps_soft", "sigma_max": -1.0}, method, images=(im0, im1))
    with pytest.raises(ValueError, match="image 1 is 128x96"):
        match_features(f0, f1, {"name": "caps_soft"}, method, images=(im0, noise_texture(96, 128)))


def test_merge_point_matches_by_hand():
    kp = {"a": np.array([[0.0, 0.0], [5.0, 5.0]], np.float32), "b": np.array([[1.0, 1.0]], np.float32),
          "c": np.array([[10.0, 10.0]], np.float32)}
    pm = {("a", "c"): PointMatches(np.array([0, 1]), np.array([[10.5, 10.2], [50.3, 50.1]], np.float32),
                                   np.array([1.0, 1.0], np.float32), np.zeros(2, np.float32)).to_array(),
          ("b", "c"): PointMatches(np.array([0]), np.array([[50.9, 50.6]], np.float32),
                                   np.array([2.0], np.float32), np.zeros(1, np.float32)).to_array(),
          # two queries predicted onto one keypoint of b: the lower sigma keeps it
          ("a", "b"): PointMatches(np.array([0, 1]), np.array([[1.5, 1.0], [0.5, 1.2]], np.float32),
                                   np.array([3.0, 2.0], np.float32), np.zeros(2, np.float32)).to_array()}
    out_kp, out_m = merge_point_matches(kp, pm, merge_px=2.0)
    # c: (10.5, 10.2) snaps onto its keypoint 0; (50.3, 50.1) and (50.9, 50.6) share the cell (25, 25): one new one
    np.testing.assert_allclose(out_kp["c"], [[10.0, 10.0], [50.6, 50.35]], atol=1e-5)
    np.testing.assert_array_equal(out_kp["a"], kp["a"])
    np.testing.assert_array_equal(out_kp["b"], kp["b"])
    assert out_m[("a", "c")].tolist() == [[0, 0], [1, 1]]
    assert out_m[("b", "c")].tolist() == [[0, 1]]
    assert out_m[("a", "b")].tolist() == [[1, 0]]
    with pytest.raises(ValueError, match="merge_px"):
        merge_point_matches(kp, pm, merge_px=0.0)
    with pytest.raises(ValueError, match="image 'd'"):
        merge_point_matches(kp, {("a", "d"): pm[("a", "c")]})


def test_point_matches_round_trip_and_refuse_bad_shapes():
    pm = PointMatches(np.array([3, 1]), np.array([[1.5, 2.5], [3.0, 4.0]], np.float32),
                      np.array([0.5, 1.0], np.float32), np.zeros(2, np.float32))
    back = PointMatches.from_array(pm.to_array())
    np.testing.assert_array_equal(back.query, [3, 1])
    np.testing.assert_array_equal(back.xy1, pm.xy1)
    np.testing.assert_allclose(pm.scores(), [1 / 1.5, 0.5])
    with pytest.raises(ValueError, match="sigma"):
        PointMatches(np.array([0]), np.zeros((1, 2)), np.zeros(2), np.zeros(1))
    with pytest.raises(ValueError, match=r"\(M, 4\)"):
        PointMatches.from_array(np.zeros((2, 2), np.int64))


# ------------------------------------------------------------------------------------------------ benchmarks
def test_caps_soft_through_the_cli_hpatches_and_homography_and_refused_where_it_does_not_apply(tmp_path, tiny_net):
    import cv2
    from hydra import compose, initialize_config_dir
    from omegaconf import open_dict

    from capslight.benchmarks.cli import CONF_DIR, run_eval

    root = tmp_path / "hp"
    d = root / "i_tex"
    d.mkdir(parents=True)
    base = noise_texture(96, 128)
    for k in range(1, 7):
        cv2.imwrite(str(d / f"{k}.ppm"), base[..., ::-1])
        if k > 1:
            np.savetxt(d / f"H_1_{k}", np.eye(3))
    torch.save({"state_dict": {f"net.{k}": v for k, v in tiny_net.state_dict().items()},
                "hyper_parameters": {"cfg": {"model": MODEL_CFG}}}, tmp_path / "m.ckpt")
    common = [f"benchmark.root={root}", "method=caps", f"ckpt={tmp_path / 'm.ckpt'}", "progress=false",
              f"cache.dir={tmp_path / 'cache'}", "method.max_keypoints=60", "plots=false"]
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfgs = {b: compose("eval", overrides=[f"benchmark={b}", "matcher=caps_soft", "matcher.cycle_px=8",
                                              "matcher.top_k=30", *common]) for b in ("hpatches", "homography")}
        bad = compose("eval", overrides=["benchmark=hpatches", "matcher=caps_soft", "methods=[caps,sift]",
                                         "matcher.cycle_px=0", *common])
        with pytest.raises(Exception, match="cycle_pxx"):
            compose("eval", overrides=["matcher=caps_soft", "matcher.cycle_pxx=1"])
    for b, cfg in cfgs.items():
        with open_dict(cfg):
            cfg.output_dir = str(tmp_path / b)
        res = run_eval(cfg)["caps"]
        assert "caps_soft" in (tmp_path / b / "results.md").read_text()
        if b == "hpatches":  # the same image six times: every prediction of a keypoint lands near it
            assert 0 < res["num_matches"]["overall"] <= 30 and res["mma"]["overall"][-1] > 0.5
            again = run_eval(cfg)["caps"]  # from the cache: the (M, 4) point matches read back
            assert again["mma"] == res["mma"]
    with open_dict(bad):
        bad.output_dir = str(tmp_path / "bad")
    with pytest.raises(ValueError, match=r"(?s)methods must all be caps.*matcher.cycle_px=0"):
        run_eval(bad)


def test_sfm_writes_the_predicted_points_as_keypoints(tmp_path, tiny_net):
    import cv2
    import pycolmap

    from capslight.benchmarks.sfm import run_sfm

    for i in range(3):
        cv2.imwrite(str(tmp_path / f"{i}.png"), noise_texture(96, 128, seed=i % 2))
    method = CapsMethod(caps=CAPS(tiny_net, device="cpu"), max_keypoints=50)
    r = run_sfm(tmp_path, method, work_dir=tmp_path / "work", match_kwargs={"name": "caps_soft", "cycle_px": None},
                progress=False)
    assert r["num_images"] == 3
    with pycolmap.Database.open(tmp_path / "work" / "database.db") as db:
        ids = {im.name: im.image_id for im in db.read_all_images()}
        n_kp = {n: len(db.read_keypoints(i)) for n, i in ids.items()}
        m01 = db.read_matches(ids["0.png"], ids["1.png"])
    feats = {n: method.extract(cv2.imread(str(tmp_path / n))[..., ::-1].copy()) for n in ids}
    assert n_kp["0.png"] == len(feats["0.png"]["keypoints"])  # never an image 1: its own keypoints only
    assert n_kp["2.png"] > len(feats["2.png"]["keypoints"])  # predicted points appended
    assert len(m01) > 0 and m01[:, 1].max() < n_kp["1.png"] and len(np.unique(m01[:, 1])) == len(m01)


def test_sigma_is_bounded_by_the_fine_window(tiny_net):
    # the scale of sigma: the fine window's cell centres span L = 4 (n - 1) px per axis, so the total variance is at
    # most 2 (L / 2)^2 (all mass on two opposite corners)
    caps = CAPS(tiny_net, device="cpu")
    im = noise_texture(96, 128, seed=3)
    m = caps.dense_maps(im)
    assert all(torch.allclose(v.norm(dim=1), torch.ones(1)) for v in m.feats.values())
    kp = np.random.default_rng(1).random((30, 2)).astype(np.float32) * [127, 95]
    r = caps.soft_match(m, caps.dense_maps(noise_texture(96, 128, seed=4)), kp)
    from capslight.models.matching_layer import window_size

    n = window_size(tuple(m.feats["fine"].shape[-2:]), tiny_net.window_frac)
    assert (r["sigma"] > 0).all() and (r["sigma"] <= np.sqrt(2) * 2 * (n - 1) + 1e-3).all()


def test_best_per_target_and_snap_to_keypoints_by_hand():
    from capslight.features.soft_matching import best_per_target, snap_to_keypoints

    assert best_per_target(np.array([2, 0, 2, -1, 0]), np.array([1.0, 3.0, 0.5, 0.1, 3.0])).tolist() == [1, 2]
    pm = PointMatches(np.array([0, 1, 2]), np.array([[10.5, 10.0], [10.0, 11.0], [40.0, 40.0]], np.float32),
                      np.array([2.0, 1.0, 1.0], np.float32), np.zeros(3, np.float32))
    idx, rows = snap_to_keypoints(pm, np.array([[0.0, 0.0], [10.0, 10.0]]), snap_px=2.0)
    assert idx.tolist() == [[1, 1]] and rows.tolist() == [1]  # query 1 has the lower sigma; (40, 40) is too far
    with pytest.raises(ValueError, match="snap_px"):
        snap_to_keypoints(pm, np.zeros((1, 2)), 0.0)


def test_export_writes_sigma_into_matches_h5_and_leaves_features_h5_as_mnn_writes_it(tmp_path, tiny_net):
    import cv2
    import h5py

    from capslight.features.export import export

    for i in range(2):
        cv2.imwrite(str(tmp_path / f"{i}.png"), noise_texture(96, 128, seed=0))  # the same image twice
    (tmp_path / "pairs.txt").write_text("0.png 1.png\n")
    method = CapsMethod(caps=CAPS(tiny_net, device="cpu"), max_keypoints=50)
    out = {}
    for name, kw in (("mnn", {}), ("soft", {"name": "caps_soft", "cycle_px": None})):
        d = tmp_path / name
        export(tmp_path, d / "features.h5", method, pairs_path=tmp_path / "pairs.txt", matches_path=d / "matches.h5",
               match_kwargs=kw, progress=False)
        with h5py.File(d / "features.h5") as f, h5py.File(d / "matches.h5") as m:
            out[name] = ({k: f["0.png"][k][()] for k in f["0.png"]}, {k: m["0.png/1.png"][k][()]
                                                                      for k in m["0.png/1.png"]})
    for k, v in out["mnn"][0].items():
        np.testing.assert_array_equal(out["soft"][0][k], v)
    assert "sigma0" not in out["mnn"][1]
    g = out["soft"][1]
    matched = g["matches0"] >= 0
    assert matched.sum() > 0 and np.isnan(g["sigma0"][~matched]).all() and (g["sigma0"][matched] > 0).all()
    np.testing.assert_allclose(g["matching_scores0"][matched], 1 / (1 + g["sigma0"][matched]), rtol=1e-6)
    assert len(np.unique(g["matches0"][matched])) == matched.sum()  # each keypoint of image 1 once


def test_export_cli_refuses_caps_soft_without_method_caps(tmp_path, capsys):
    from capslight.features.export import main

    with pytest.raises(SystemExit):
        main([f"images={tmp_path}", f"output={tmp_path / 'f.h5'}", "method=sift", "matcher=caps_soft",
              f"pairs={tmp_path / 'p.txt'}", f"matches={tmp_path / 'm.h5'}"])
    assert "matcher=caps_soft needs method=caps" in capsys.readouterr().err
