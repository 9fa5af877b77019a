"""CAPS end to end with a randomly initialised tiny CAPSNet: extract, checkpoint loading, benchmarks, CLI, export."""

from __future__ import annotations

import json

import cv2
import h5py
import numpy as np
import pytest
import torch

from capslight import CAPS, match_pair
from capslight.benchmarks.hpatches import evaluate_hpatches
from capslight.features.caps_method import CapsMethod
from capslight.features.classical import SiftMethod
from capslight.features.descriptors import sift_describe
from capslight.keypoints import grid_points
from capslight.models.caps_net import CAPSNet
from tests.helpers.eval_runs import assert_eval_refuses, assert_extract_refuses, run_eval_variants
from tests.helpers.hpatches_layout import noise_texture, write_sequence
from tests.helpers.shards import distinct_images

MODEL_CFG = {"backbone": {"name": "resnet18", "weights": None, "coarse_dim": 32, "fine_dim": 32},
             "matching": {"similarity": "correlation", "temperature": 0.1, "window_frac": 0.125,
                          "window_center": "argmax"}, "coarse_to_fine": True, "channels_last": False}


@pytest.fixture(scope="module")
def tiny_hpatches(tmp_path_factory):
    """Two HPatches-layout sequences (i_ and v_) of 120x160 textures with known homographies."""
    root = tmp_path_factory.mktemp("hp")
    base = noise_texture(120, 160)
    write_sequence(root / "i_tex", base, gains=[(1 - 0.08 * k, 5 * k) for k in range(2, 7)])
    rot = [np.radians(3 * k) for k in range(2, 7)]
    write_sequence(root / "v_tex", base, homographies=[
        np.array([[np.cos(a), -np.sin(a), 4.0 * k], [np.sin(a), np.cos(a), -2.0 * k], [0, 0, 1]])
        for k, a in zip(range(2, 7), rot)])
    return root


@pytest.fixture(scope="module")
def tiny_net():
    torch.manual_seed(0)
    return CAPSNet.from_config(MODEL_CFG).eval()


def test_extract_shapes_norms_and_batching(tiny_net):
    caps = CAPS(tiny_net, device="cpu")
    im0, im1 = noise_texture(100, 130, 1), noise_texture(64, 96, 2)  # sizes not multiples of 16: the net pads
    f = caps.extract(im0, keypoints="sift", max_keypoints=50, return_dense=True)
    assert f["keypoints"].shape[1] == 2 and 0 < len(f["keypoints"]) <= 50
    assert f["descriptors"].shape == (len(f["keypoints"]), 64)
    np.testing.assert_allclose(np.linalg.norm(f["descriptors"], axis=1), 1.0, atol=1e-5)
    assert set(f["dense"]) == {"coarse", "fine"}
    # batched over a list (two sizes) == one by one; given keypoints are kept in order
    kp = [np.array([[0, 0], [129, 99], [10.5, 20.25]], np.float32), np.array([[5, 5]], np.float32)]
    both = caps.extract([im0, im1], keypoints=kp)
    for b, im, k in zip(both, (im0, im1), kp):
        single = caps.extract(im, keypoints=k)
        np.testing.assert_array_equal(b["keypoints"], k)
        np.testing.assert_allclose(b["descriptors"], single["descriptors"], atol=1e-5)
    # the float tensor input path agrees with uint8 input
    t = torch.from_numpy(im0).permute(2, 0, 1).float() / 255
    np.testing.assert_allclose(caps.extract(t, keypoints=kp[0])["descriptors"], both[0]["descriptors"], atol=1e-5)
    dense = caps.extract(im1)  # no keypoints: the stride-4 grid
    assert len(dense["keypoints"]) == (64 // 4) * (96 // 4)
    m = match_pair(f, f)
    # a set matched with itself: every keypoint to itself. SIFT may detect one location twice (two orientations,
    # one CAPS descriptor), and the tie may pair the two copies: every match joins a location to itself, and
    # every location is matched
    np.testing.assert_array_equal(m["mkpts0"], m["mkpts1"])
    np.testing.assert_allclose(m["distances"], 0, atol=1e-3)
    assert {tuple(p) for p in m["mkpts0"].tolist()} == {tuple(p) for p in f["keypoints"].tolist()}
    g = caps.extract(im0, keypoints=grid_points(im0.shape[:2], 8))  # distinct points: exactly the identity
    assert match_pair(g, g)["matches"].tolist() == [[i, i] for i in range(len(g["keypoints"]))]
    with pytest.raises(ValueError, match="uint8"):
        caps.extract(im0.astype(np.float32))
    with pytest.raises(ValueError, match="outside"):
        caps.extract(im0, keypoints=np.array([[500.0, 0.0]], np.float32))


def test_extract_levels(tiny_net):
    im = noise_texture(64, 96, 3)
    kp = np.array([[1, 2], [50.5, 30.25], [95, 63]], np.float32)
    both = CAPS(tiny_net, device="cpu").extract(im, keypoints=kp)["descriptors"]
    fine_caps = CAPS(tiny_net, device="cpu", levels=("fine",))
    fine = fine_caps.extract(im, keypoints=kp)["descriptors"]
    coarse = fine_caps.extract(im, keypoints=kp, levels=["coarse"])["descriptors"]  # the call overrides
    assert fine.shape == (3, 32) and coarse.shape == (3, 32)
    np.testing.assert_allclose(np.concatenate([coarse, fine], 1) / np.sqrt(2), both, atol=1e-6)
    assert fine_caps.extract(im, keypoints=np.zeros((0, 2), np.float32))["descriptors"].shape == (0, 32)
    with pytest.raises(ValueError, match="levels="):
        CAPS(tiny_net, device="cpu", levels=("coarse", "fnie"))


def test_coarse_weight_from_the_checkpoint_an_override_and_the_level_views(tmp_path, tiny_net):
    """The checkpoint's ``model.descriptor_coarse_weight`` is the default of CAPS and of the eval method; a method's
    ``coarse_weight`` overrides it without touching a shared CAPS, enters the cache key, and the level views still
    give each unit level."""
    im = noise_texture(64, 96, 3)
    kp = np.array([[1, 2], [50.5, 30.25], [95, 63]], np.float32)
    base = CAPS(tiny_net, device="cpu")
    coarse = base.extract(im, keypoints=kp, levels=["coarse"])["descriptors"]
    fine = base.extract(im, keypoints=kp, levels=["fine"])["descriptors"]
    want = np.concatenate([0.5 * coarse, fine], 1) / np.sqrt(1.25)
    sd = {f"net.{k}": v for k, v in tiny_net.state_dict().items()}
    model = {**MODEL_CFG, "descriptor_coarse_weight": 0.5}
    torch.save({"state_dict": sd, "hyper_parameters": {"cfg": {"model": model}}}, tmp_path / "w.ckpt")
    from_ckpt = CAPS.from_checkpoint(tmp_path / "w.ckpt", device="cpu")
    assert from_ckpt.descriptor_coarse_weight == 0.5
    np.testing.assert_allclose(from_ckpt.extract(im, keypoints=kp)["descriptors"], want, atol=1e-6)
    np.testing.assert_allclose(CAPS(tiny_net, device="cpu", coarse_weight=0.5).extract(im, keypoints=kp)["descriptors"],
                               want, atol=1e-6)
    method = CapsMethod(caps=base, coarse_weight=0.5)
    assert base.coarse_weight is None and base.descriptor_coarse_weight == 1.0  # the shared CAPS is left alone
    np.testing.assert_allclose(method.describe(im, kp), want, atol=1e-6)
    np.testing.assert_allclose(method.level("coarse").describe(im, kp), coarse, atol=1e-6)
    np.testing.assert_allclose(method.level("fine").describe(im, kp), fine, atol=1e-6)
    assert method._config()["coarse_weight"] == 0.5 and "coarse_weight" not in CapsMethod(caps=base)._config()
    for bad in (0, -0.5, float("nan")):
        with pytest.raises(ValueError, match="coarse_weight"):
            CapsMethod(caps=base, coarse_weight=bad)
        with pytest.raises(ValueError, match="coarse_weight"):
            CAPS(tiny_net, device="cpu", coarse_weight=bad)


def test_from_checkpoint_weights_only(tmp_path, tiny_net):
    ckpt = {"state_dict": {f"net.{k}": v for k, v in tiny_net.state_dict().items()},
            "hyper_parameters": {"cfg": {"model": MODEL_CFG}}}
    torch.save(ckpt, tmp_path / "m.ckpt")
    caps = CAPS.from_checkpoint(tmp_path / "m.ckpt", device="cpu")
    im = noise_texture(64, 80, 3)
    kp = np.array([[10, 10], [40, 30]], np.float32)
    np.testing.assert_allclose(caps.extract(im, keypoints=kp)["descriptors"],
                               CAPS(tiny_net, device="cpu").extract(im, keypoints=kp)["descriptors"], atol=1e-6)
    torch.save({"state_dict": {}}, tmp_path / "bad.ckpt")
    with pytest.raises(ValueError, match="bad.ckpt"):
        CAPS.from_checkpoint(tmp_path / "bad.ckpt")
    # weights of a 32-d net under a config that says 64-d (another backbone set-up): the file is named
    other = {**MODEL_CFG, "backbone": {**MODEL_CFG["backbone"], "coarse_dim": 64}}
    torch.save({**ckpt, "hyper_parameters": {"cfg": {"model": other}}}, tmp_path / "mismatch.ckpt")
    with pytest.raises(ValueError, match=r"(?s)mismatch.ckpt: its weights do not fit .*'resnet18'.*size mismatch"):
        CAPS.from_checkpoint(tmp_path / "mismatch.ckpt")


def test_caps_and_sift_through_the_same_hpatches_path(tiny_hpatches, tiny_net, tmp_path):
    from capslight.benchmarks.cache import PredictionCache

    caps = CapsMethod(caps=CAPS(tiny_net, device="cpu"), max_keypoints=200)
    with PredictionCache(tmp_path / "cache", "x") as cache:
        r = evaluate_hpatches(tiny_hpatches, caps, cache=cache, progress=False)
        r2 = evaluate_hpatches(tiny_hpatches, caps, cache=cache, progress=False)
        assert cache.hits == 12 + 10  # 12 images and 10 pairs came from the cache the second time
    assert r["mma"] == r2["mma"]
    s = evaluate_hpatches(tiny_hpatches, SiftMethod(max_keypoints=200), progress=False)
    assert set(r["mma"]) == set(s["mma"]) == {"overall", "i", "v"}
    assert r["num_pairs"]["overall"] == 10
    # SIFT on a photometric change with the identity homography and a mild rotation is near perfect
    assert s["mma"]["i"][2] > 0.9 and s["mma"]["v"][2] > 0.6
    assert all(0 <= v <= 1 for v in r["mma"]["overall"])


def test_cli_runs_all_methods_and_rejects_misspelt_keys(tiny_hpatches, tiny_net, tmp_path):
    from hydra import compose, initialize_config_dir
    from omegaconf import open_dict

    from capslight.benchmarks.cli import CONF_DIR, run_eval

    ckpt = {"state_dict": {f"net.{k}": v for k, v in tiny_net.state_dict().items()},
            "hyper_parameters": {"cfg": {"model": MODEL_CFG}}}
    torch.save(ckpt, tmp_path / "m.ckpt")
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=[
            "benchmark=homography", f"benchmark.root={tiny_hpatches}", "methods=[sift,rootsift,orb,caps]",
            f"ckpt={tmp_path / 'm.ckpt'}", f"cache.dir={tmp_path / 'cache'}", "progress=false",
            "method.max_keypoints=300"])
        with pytest.raises(Exception, match="benchmark.rooot|rooot"):
            compose("eval", overrides=["benchmark.rooot=x"])
    with open_dict(cfg):
        cfg.output_dir = str(tmp_path / "out")
    res = run_eval(cfg)
    assert list(res) == ["sift", "rootsift", "orb", "caps"]
    table = (tmp_path / "out" / "results.md").read_text()
    for name in res:
        assert f"| {name} | overall |" in table
    data = json.loads((tmp_path / "out" / "results.json").read_text())
    assert data["results"]["sift"]["accuracy"]["i"][0] == 1.0  # identity H, photometric change only
    assert (tmp_path / "out" / "matches_caps_i_tex.png").is_file()


def test_cli_method_levels_run_and_get_their_own_cache(tiny_hpatches, tiny_net, tmp_path):
    from hydra import compose, initialize_config_dir
    from omegaconf import open_dict

    from capslight.benchmarks.cli import CONF_DIR, run_eval

    ckpt = {"state_dict": {f"net.{k}": v for k, v in tiny_net.state_dict().items()},
            "hyper_parameters": {"cfg": {"model": MODEL_CFG}}}
    torch.save(ckpt, tmp_path / "m.ckpt")
    results = {}
    for levels in ("[coarse,fine]", "[fine]"):
        with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
            cfg = compose("eval", overrides=[
                "benchmark=hpatches", f"benchmark.root={tiny_hpatches}", "method=caps", f"method.levels={levels}",
                f"ckpt={tmp_path / 'm.ckpt'}", f"cache.dir={tmp_path / 'cache'}", "progress=false", "plots=false",
                "method.max_keypoints=200"])
        with open_dict(cfg):
            cfg.output_dir = str(tmp_path / levels.strip("[]").replace(",", "_"))
        results[levels] = run_eval(cfg)["caps"]
    # two cache files (the level choice is part of the key), and the fine-only run is not the cached default
    assert len(list((tmp_path / "cache" / "hpatches").glob("caps-*"))) == 2
    assert results["[fine]"]["num_matches"] != results["[coarse,fine]"]["num_matches"]
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=[
            "benchmark=hpatches", f"benchmark.root={tiny_hpatches}", "method=caps", "method.coarse_weight=0.5",
            f"ckpt={tmp_path / 'm.ckpt'}", f"cache.dir={tmp_path / 'cache'}", "progress=false", "plots=false",
            "method.max_keypoints=200"])
    with open_dict(cfg):
        cfg.output_dir = str(tmp_path / "weighted")
    weighted = run_eval(cfg)["caps"]
    assert len(list((tmp_path / "cache" / "hpatches").glob("caps-*"))) == 3  # the weight is part of the key too
    assert weighted["mma"] != results["[coarse,fine]"]["mma"]
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        bad = compose("eval", overrides=[f"benchmark.root={tiny_hpatches}", "method=caps", "method.levels=[fnie]",
                                         f"ckpt={tmp_path / 'm.ckpt'}"])
        bad_weight = compose("eval", overrides=[f"benchmark.root={tiny_hpatches}", "method=caps",
                                                "method.coarse_weight=0", f"ckpt={tmp_path / 'm.ckpt'}"])
    with pytest.raises(ValueError, match="method.levels"):
        run_eval(bad)
    with pytest.raises(ValueError, match="method.coarse_weight=0"):
        run_eval(bad_weight)


def test_pck_dense(tiny_hpatches, tiny_net):
    from capslight.benchmarks.pck import evaluate_pck

    s = evaluate_pck(tiny_hpatches, SiftMethod(), query_step=24, dense_stride=8, progress=False)
    c = evaluate_pck(tiny_hpatches, CapsMethod(caps=CAPS(tiny_net, device="cpu")), query_step=24, dense_stride=8,
                     progress=False)
    for r in (s, c):
        assert r["num_pairs"]["overall"] == 10 and np.all(np.diff(r["pck"]["overall"]) >= 0)
    # dense SIFT on the identity-homography illumination pairs: most grid points land on their own cell
    assert s["pck"]["i"][2] > 0.5


def test_shards_eval_caps_vs_sift(tiny_synth, tiny_net):
    from capslight.benchmarks.shard_pairs import evaluate_shards, format_markdown

    shards = sorted((tiny_synth / "test").glob("*.h5"))
    res = evaluate_shards(shards, {"caps": CapsMethod(caps=CAPS(tiny_net, device="cpu")), "sift": SiftMethod()},
                          max_pairs=3, num_keypoints=256, progress=False)
    assert res["num_pairs"] == 3
    for name in ("caps", "sift"):
        assert len(res["methods"][name]["mma"]) == 3 and f"{name}/mma@3" in res["flat"]
    # SIFT matches on a synthetic pose pair with exact depth are mostly right within 5 px
    assert res["methods"]["sift"]["mma"][2] > 0.3
    md = format_markdown(res)
    assert "| caps |" in md and "| sift |" in md
    # the RANSACs run on threads beside the extraction; each is seeded, so the thread count changes nothing
    for workers in (1, 3):
        again = evaluate_shards(shards, {"caps": CapsMethod(caps=CAPS(tiny_net, device="cpu")), "sift": SiftMethod()},
                                max_pairs=3, num_keypoints=256, progress=False, pose_workers=workers)
        assert again["flat"] == res["flat"], workers


def test_shards_eval_level_rows_cost_no_forward_pass(tiny_synth, tiny_net, monkeypatch):
    """``make train``'s three CAPS rows (coarse || fine and each level) run the network once per image (an image in
    two of the pairs, once too), and each level row equals extracting that level alone."""
    from capslight.benchmarks.shard_pairs import evaluate_shards

    caps = CAPS(tiny_net, device="cpu")
    calls = []
    features = tiny_net.features
    monkeypatch.setattr(tiny_net, "features", lambda x: calls.append(x.shape) or features(x))
    method = CapsMethod(caps=caps)
    rows = {"caps": method, "caps[coarse]": method.level("coarse"), "caps[fine]": method.level("fine")}
    shards = sorted((tiny_synth / "test").glob("*.h5"))
    res = evaluate_shards(shards, rows, max_pairs=3, num_keypoints=128, progress=False)
    assert res["num_pairs"] == 3 and len(calls) == len(distinct_images(shards[0], 3))  # one pass per image
    monkeypatch.undo()
    alone = evaluate_shards(shards, {f"caps[{lv}]": CapsMethod(caps=caps, levels=[lv]) for lv in ("coarse", "fine")},
                            max_pairs=3, num_keypoints=128, progress=False)
    for name, r in alone["methods"].items():
        assert r["mma"] == pytest.approx(res["methods"][name]["mma"]), name
        assert r["num_matches"] == res["methods"][name]["num_matches"], name


def test_a_weighted_descriptor_adds_the_papers_row_at_no_forward_pass(tiny_synth, tiny_net, monkeypatch):
    """Under a coarse weight other than 1, the post-training evaluation adds ``caps[w=1]`` (the paper's
    concatenation): a view of the same descriptor that scores what a separate weight-1 method scores."""
    from capslight.benchmarks.shard_pairs import evaluate_shards
    from capslight.training.evaluate import _caps_methods

    assert set(_caps_methods(CAPS(tiny_net, device="cpu"), per_level=True)) == {"caps", "caps[coarse]", "caps[fine]"}
    rows = _caps_methods(CAPS(tiny_net, device="cpu", coarse_weight=0.5), per_level=True)
    assert set(rows) == {"caps", "caps[coarse]", "caps[fine]", "caps[w=1]"}
    calls = []
    features = tiny_net.features
    monkeypatch.setattr(tiny_net, "features", lambda x: calls.append(x.shape) or features(x))
    shards = sorted((tiny_synth / "test").glob("*.h5"))
    res = evaluate_shards(shards, rows, max_pairs=3, num_keypoints=128, progress=False)
    assert len(calls) == len(distinct_images(shards[0], 3))  # one pass per image of the three pairs
    monkeypatch.undo()
    paper = evaluate_shards(shards, {"caps": CapsMethod(caps=CAPS(tiny_net, device="cpu"))}, max_pairs=3,
                            num_keypoints=128, progress=False)["methods"]["caps"]
    assert res["methods"]["caps[w=1]"]["mma"] == pytest.approx(paper["mma"])
    assert res["methods"]["caps[w=1]"]["num_matches"] == paper["num_matches"]
    with pytest.raises(ValueError, match="coarse_weight"):
        CapsMethod(caps=CAPS(tiny_net, device="cpu")).reweighted(0.0)


def test_export_cli_writes_hloc_files(tiny_hpatches, tmp_path):
    from capslight.features.export import main

    seq = tiny_hpatches / "v_tex"
    (tmp_path / "pairs.txt").write_text("1.ppm 2.ppm\n1.ppm 3.ppm\n")
    main([f"images={seq}", f"output={tmp_path / 'f.h5'}", "method=sift", f"pairs={tmp_path / 'pairs.txt'}",
          f"matches={tmp_path / 'm.h5'}", "max_keypoints=100"])
    with h5py.File(tmp_path / "f.h5") as f, h5py.File(tmp_path / "m.h5") as m:
        assert set(f) == {"1.ppm", "2.ppm", "3.ppm"}
        n0 = f["1.ppm/keypoints"].shape[0]
        assert f["1.ppm/descriptors"].shape == (128, n0) and f["1.ppm/image_size"][()].tolist() == [160, 120]
        m0 = m["1.ppm/2.ppm/matches0"][()]
        assert m0.shape == (n0,) and (m0 >= -1).all() and (m0 < f["2.ppm/keypoints"].shape[0]).all()
        # exported matches are geometrically right for most keypoints
        H = np.loadtxt(seq / "H_1_2")
        k0, k1 = f["1.ppm/keypoints"][()], f["2.ppm/keypoints"][()]
        ok = m0 >= 0
        p = np.c_[k0[ok], np.ones(ok.sum())] @ H.T
        err = np.linalg.norm(p[:, :2] / p[:, 2:] - k1[m0[ok]], axis=1)
        assert (err < 3).mean() > 0.6


def test_export_of_one_image_works_and_an_empty_folder_is_named(tiny_hpatches, tmp_path):
    import shutil

    from capslight.features.export import main

    one = tmp_path / "one"
    one.mkdir()
    shutil.copy(tiny_hpatches / "v_tex" / "1.ppm", one / "1.ppm")
    main([f"images={one}", f"output={tmp_path / 'f.h5'}", "method=sift", "max_keypoints=50"])
    with h5py.File(tmp_path / "f.h5") as f:
        assert set(f) == {"1.ppm"} and 0 < f["1.ppm/keypoints"].shape[0] <= 50
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match=f"at least 1 image.*{empty}; found 0"):
        main([f"images={empty}", f"output={tmp_path / 'g.h5'}", "method=sift"])
    assert not (tmp_path / "g.h5").exists()


def test_export_refuses_caps_options_for_another_method(tiny_hpatches, tmp_path, capsys):
    from capslight.features.export import main

    with pytest.raises(SystemExit):
        main([f"images={tiny_hpatches / 'v_tex'}", f"output={tmp_path / 'f.h5'}", "method=sift",
              "coarse_weight=0.5"])
    assert "coarse_weight applies to method=caps, not sift" in capsys.readouterr().err
    assert not (tmp_path / "f.h5").exists()


def test_failing_or_killed_export_leaves_no_partial_file(tiny_hpatches, tmp_path):
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    from capslight.features.export import export

    images = tmp_path / "images"
    shutil.copytree(tiny_hpatches / "v_tex", images)
    out = tmp_path / "features.h5"
    sift = SiftMethod(max_keypoints=50)
    export(images, out, sift, names=["1.ppm", "2.ppm"], progress=False)
    before = out.read_bytes()
    (images / "4.ppm").write_bytes(b"not an image")  # the third image of the next run fails to decode
    with pytest.raises(ValueError, match="4.ppm"):
        export(images, out, sift, names=["3.ppm", "5.ppm", "4.ppm", "6.ppm"], progress=False)
    assert out.read_bytes() == before  # the earlier, complete file as it was; no image of the failed run in it
    assert sorted(p.name for p in tmp_path.iterdir()) == ["features.h5", "images"]
    # killed (SIGKILL) after the first image: nothing under the final name, the partial file named as such
    script = (
        "import os, signal\n"
        "import capslight.features.export as ex\n"
        "from capslight.features.classical import SiftMethod\n"
        "write = ex.write_features\n"
        "def write_then_die(*a):\n"
        "    write(*a)\n"
        "    os.kill(os.getpid(), signal.SIGKILL)\n"
        "ex.write_features = write_then_die\n"
        f"ex.export({str(images)!r}, {str(tmp_path / 'new.h5')!r}, SiftMethod(max_keypoints=50), "
        "names=['1.ppm', '2.ppm'], progress=False)\n")
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120,
                       cwd=Path(__file__).resolve().parents[2])
    assert r.returncode == -9, r.stderr
    assert not (tmp_path / "new.h5").exists()
    assert [p.name.split("-")[0] for p in tmp_path.glob("new.h5.partial-*")] == ["new.h5.partial"]


def _h5_tree(path):
    """Every dataset of an HDF5 file as bytes, so two files compare exactly."""
    out = {}
    with h5py.File(path) as f:
        f.visititems(lambda k, v: out.__setitem__(k, v[()].tobytes()) if isinstance(v, h5py.Dataset) else None)
    return out


def test_export_into_existing_files_keeps_equal_features_and_refuses_other_ones(tiny_hpatches, tiny_net, tmp_path):
    """An image features.h5 holds already is kept when extracted alike; other features of it (128-d SIFT beside
    64-d CAPS, or a replaced photo) are refused naming the file, the image and what differs, nothing written."""
    import shutil

    from capslight.features.export import main

    images = tmp_path / "images"
    shutil.copytree(tiny_hpatches / "v_tex", images)
    f, m = tmp_path / "features.h5", tmp_path / "matches.h5"
    (tmp_path / "pairs.txt").write_text("1.ppm 2.ppm\n")
    (tmp_path / "more.txt").write_text("1.ppm 2.ppm\n1.ppm 3.ppm\n")
    sift = [f"images={images}", f"output={f}", f"matches={m}", "method=sift",
            "max_keypoints=60"]
    main(sift + [f"pairs={tmp_path / 'pairs.txt'}"])
    before = _h5_tree(f)
    main(sift + [f"pairs={tmp_path / 'more.txt'}"])  # the same features again, plus one image and pair
    after = _h5_tree(f)
    assert {k: v for k, v in after.items() if not k.startswith("3.ppm")} == before
    with h5py.File(m) as mf:
        assert sorted(mf["1.ppm"]) == ["2.ppm", "3.ppm"]
    before, before_m = _h5_tree(f), _h5_tree(m)
    torch.save({"state_dict": {f"net.{k}": v for k, v in tiny_net.state_dict().items()},
                "hyper_parameters": {"cfg": {"model": MODEL_CFG}}}, tmp_path / "m.ckpt")
    caps = [f"images={images}", f"output={f}", f"matches={m}", "method=caps", f"ckpt={tmp_path / 'm.ckpt'}",
            "max_keypoints=60", f"pairs={tmp_path / 'more.txt'}"]
    with pytest.raises(ValueError, match=rf"{f} already holds '1.ppm' with other features.*\(128-d descriptors "
                                         r"in the file, 64-d now\).*2 other image\(s\).*2.ppm, 3.ppm"):
        main(caps)
    cv2.imwrite(str(images / "2.ppm"), noise_texture(120, 160, seed=7))  # another photo under the same name
    with pytest.raises(ValueError, match=r"holds '2.ppm' with other features.*keypoints"):
        main(sift + [f"pairs={tmp_path / 'more.txt'}"])
    assert _h5_tree(f) == before and _h5_tree(m) == before_m
    assert sorted(p.name for p in tmp_path.iterdir()) == ["features.h5", "images", "m.ckpt", "matches.h5",
                                                          "more.txt", "pairs.txt"]


def test_two_concurrent_exports_into_one_file_both_land(tiny_hpatches, tmp_path):
    """Two processes export other images into one features.h5 at once: the second waits for the first (and says
    so), then adds its images to the first's file; both succeed and the file holds all images."""
    import subprocess
    import sys
    import time
    from pathlib import Path

    images, out = tiny_hpatches / "v_tex", tmp_path / "features.h5"
    ready, go = tmp_path / "ready", tmp_path / "go"
    first = (
        "import os, time\n"
        "import capslight.features.export as ex\n"
        "from capslight.features.classical import SiftMethod\n"
        "write = ex.write_features\n"
        "def write_then_hold(*a):\n"
        "    write(*a)\n"
        f"    open({str(ready)!r}, 'w').close()\n"
        f"    while not os.path.exists({str(go)!r}):\n"
        "        time.sleep(0.05)\n"
        "ex.write_features = write_then_hold\n"
        f"ex.export({str(images)!r}, {str(out)!r}, SiftMethod(max_keypoints=50), names=['1.ppm', '2.ppm'], "
        "progress=False)\n")
    second = (
        "import capslight.features.export as ex\n"
        "from capslight.features.classical import SiftMethod\n"
        f"ex.export({str(images)!r}, {str(out)!r}, SiftMethod(max_keypoints=50), names=['3.ppm', '4.ppm'], "
        "progress=False)\n")
    repo = Path(__file__).resolve().parents[2]
    a = subprocess.Popen([sys.executable, "-c", first], cwd=repo, stderr=subprocess.PIPE, text=True)
    b = None
    try:
        deadline = time.monotonic() + 300  # a guard against a hang, not a timing the test checks
        while not ready.exists():
            assert a.poll() is None, a.stderr.read()
            assert time.monotonic() < deadline, "the first export never wrote an image"
            time.sleep(0.05)
        b = subprocess.Popen([sys.executable, "-c", second], cwd=repo, stderr=subprocess.PIPE, text=True)
        said = []
        for line in b.stderr:  # until the second says it waits (or ends without waiting)
            said.append(line)
            if "waiting for" in line:
                break
        go.touch()
        b_err = "".join(said) + b.stderr.read()
        assert b.wait(timeout=300) == 0, b_err
        assert a.wait(timeout=300) == 0, a.stderr.read()
    finally:
        go.touch()
        for p in (a, b):
            if p is not None and p.poll() is None:
                p.kill()
    assert f"waiting for {out}: another export (pid {a.pid}) is writing it" in b_err
    with h5py.File(out) as f:
        assert sorted(f) == ["1.ppm", "2.ppm", "3.ppm", "4.ppm"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["features.h5", "go", "ready"]  # no lock, no partial


def test_export_writes_an_image_too_small_for_caps_without_keypoints_and_names_it(tiny_hpatches, tiny_net,
                                                                                    tmp_path, capsys):
    """A 1x1 image among photos: CAPS cannot run on it (shorter than its coarse stride), so it is written with no
    keypoints, as COLMAP keeps a featureless image (hloc's import reads every image of the folder), and named."""
    import json
    import shutil

    from capslight.features.export import main

    images = tmp_path / "images"
    images.mkdir()
    for k in (1, 2):
        shutil.copy(tiny_hpatches / "v_tex" / f"{k}.ppm", images / f"{k}.ppm")
    cv2.imwrite(str(images / "dot.png"), np.full((1, 1, 3), 200, np.uint8))
    torch.save({"state_dict": {f"net.{k}": v for k, v in tiny_net.state_dict().items()},
                "hyper_parameters": {"cfg": {"model": MODEL_CFG}}}, tmp_path / "m.ckpt")
    (tmp_path / "pairs.txt").write_text("1.ppm 2.ppm\n1.ppm dot.png\n")
    main([f"images={images}", f"output={tmp_path / 'f.h5'}", "method=caps", f"ckpt={tmp_path / 'm.ckpt'}",
          "max_keypoints=60", f"pairs={tmp_path / 'pairs.txt'}",
          f"matches={tmp_path / 'm.h5'}"])
    out, err = capsys.readouterr()
    assert f"{images / 'dot.png'} (1x1 px: shorter than the 16 px that caps needs): written with no keypoints" in err
    summary = json.loads(out.strip().replace("'", '"'))
    assert list(summary["no_features"]) == ["dot.png"]
    with h5py.File(tmp_path / "f.h5") as f, h5py.File(tmp_path / "m.h5") as m:
        assert f["dot.png/keypoints"].shape == (0, 2) and f["dot.png/descriptors"].shape == (64, 0)
        assert f["dot.png/image_size"][()].tolist() == [1, 1]
        assert f["1.ppm/descriptors"].shape[0] == 64 and f["1.ppm/keypoints"].shape[0] > 10
        assert (m["1.ppm/dot.png/matches0"][()] == -1).all()
        assert (m["1.ppm/2.ppm/matches0"][()] >= 0).sum() > 10


def test_export_refuses_unusable_outputs_before_reading_an_image(tiny_hpatches, tmp_path, monkeypatch):
    """An output that is a folder, another kind of file, lies under a file, or is the matches file too: refused
    naming it before any image is read, and nothing there changes."""
    import capslight.features.export as ex

    def no_reading(path):
        raise AssertionError(f"read {path} before the outputs were checked")

    monkeypatch.setattr(ex, "read_image", no_reading)
    seq = tiny_hpatches / "v_tex"
    (tmp_path / "pairs.txt").write_text("1.ppm 2.ppm\n")
    (tmp_path / "folder").mkdir()
    (tmp_path / "notes.txt").write_text("mine")
    run = [f"images={seq}", "method=sift", f"pairs={tmp_path / 'pairs.txt'}"]
    for output, matches, msg in (
            ("folder", "m.h5", r"output=.*folder is a directory; give the file to write \(e.g. .*features.h5\)"),
            ("f.h5", "folder", r"matches=.*folder is a directory"),
            ("notes.txt", "m.h5", r"output=.*notes.txt exists and is not an HDF5 file"),
            ("notes.txt/f.h5", "m.h5", r"output=.*notes.txt/f.h5: .*notes.txt is not a directory"),
            ("f.h5", "f.h5", r"output= and matches= are the same file")):
        with pytest.raises(ValueError, match=msg):
            ex.main(run + [f"output={tmp_path / output}", f"matches={tmp_path / matches}"])
    assert (tmp_path / "notes.txt").read_text() == "mine" and not any((tmp_path / "folder").iterdir())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder", "notes.txt", "pairs.txt"]


def test_exif_rotated_jpeg_keypoints_land_where_pycolmap_reads_the_pixels(tmp_path):
    """A JPEG with an EXIF orientation tag (6: turn 90 degrees to view): capslight reads the pixels as stored,
    as pycolmap does, so exported keypoints sit on the blobs of pycolmap's image and the sizes agree; the shard
    decoder (data photos, training) reads the bytes the same way."""
    import pycolmap
    from PIL import Image

    from capslight.data.shards import decode_image
    from capslight.features.export import main
    from capslight.image import read_image

    h, w = 90, 140
    centres = [(20, 20), (52, 66), (100, 28), (122, 70), (76, 44)]
    raw = np.zeros((h, w, 3), np.uint8)
    for x, y in centres:
        cv2.circle(raw, (x, y), 4, (255, 255, 255), -1)
    raw = cv2.GaussianBlur(raw, (0, 0), 1.0)
    images = tmp_path / "images"
    images.mkdir()
    exif = Image.Exif()
    exif[0x0112] = 6  # Orientation: rotate 90 CW to display
    Image.fromarray(raw).save(images / "turned.jpg", exif=exif.tobytes(), quality=100)
    assert cv2.imread(str(images / "turned.jpg")).shape[:2] == (w, h)  # OpenCV by default turns it upright

    main([f"images={images}", f"output={tmp_path / 'f.h5'}", "method=sift"])
    pixels = pycolmap.Bitmap.read(str(images / "turned.jpg"), True).to_array()
    db = tmp_path / "database.db"
    pycolmap.Database.open(db).close()
    pycolmap.import_images(db, images, pycolmap.CameraMode.PER_IMAGE, ["turned.jpg"], pycolmap.ImageReaderOptions())
    with pycolmap.Database.open(db) as d:
        cam = d.read_all_cameras()[0]
    with h5py.File(tmp_path / "f.h5") as f:
        kp, size = f["turned.jpg/keypoints"][()], f["turned.jpg/image_size"][()].tolist()
    assert size == [cam.width, cam.height] == [pixels.shape[1], pixels.shape[0]] == [w, h]
    _, _, _, found = cv2.connectedComponentsWithStats((pixels[..., 0] > 128).astype(np.uint8))
    found = found[1:]
    assert len(found) == len(centres)
    dist = np.linalg.norm(kp[:, None] - found[None], axis=2)
    # every blob has a keypoint on it; most keypoints are on a blob (a coarse DoG scale may span two)
    assert (dist.min(axis=0) < 1.0).all() and (dist.min(axis=1) < 2.0).mean() > 0.8
    np.testing.assert_array_equal(read_image(images / "turned.jpg"), pixels)
    np.testing.assert_array_equal(decode_image((images / "turned.jpg").read_bytes()), pixels)


def test_feature_method_resize_maps_keypoints_back_by_hand():
    """SIFT descriptors at grid keypoints with resize: the grid is laid on the resized image and its points come
    back in the original image's pixels (centre of the top-left pixel at 0): x = (x_resized + 0.5) / s - 0.5."""
    im = noise_texture(64, 96, 5)  # longer side 96 -> resize=48: s = 0.5, a 32 x 48 image
    small = cv2.resize(im, (48, 32), interpolation=cv2.INTER_AREA)
    method = SiftMethod(detector="grid", resize=48, max_keypoints=None)
    f = method.extract(im)
    # grid step 8 on 32 x 48: x_resized = 3.5, 11.5, ..., 43.5 and y_resized = 3.5, ..., 27.5 -> 2 x + 0.5
    xs, ys = [7.5, 23.5, 39.5, 55.5, 71.5, 87.5], [7.5, 23.5, 39.5, 55.5]
    np.testing.assert_array_equal(f["keypoints"], [[x, y] for y in ys for x in xs])
    assert f["image_hw"].tolist() == [64, 96]
    at_small = np.array([[x, y] for y in (3.5, 11.5, 19.5, 27.5) for x in (3.5, 11.5, 19.5, 27.5, 35.5, 43.5)],
                        np.float32)
    np.testing.assert_allclose(f["descriptors"], sift_describe(small, at_small), atol=1e-6)
    # describe: points given in the original image are described where they fall in the resized one
    kp = np.array([[0, 0], [95, 63], [10.5, 20.25]], np.float32)
    mapped = np.array([[-0.25, -0.25], [47.25, 31.25], [5.0, 9.875]], np.float32)  # (x + 0.5) * 0.5 - 0.5
    np.testing.assert_allclose(method.describe(im, kp), sift_describe(small, mapped), atol=1e-6)
    # without resize the method sees the native image
    assert len(SiftMethod(detector="grid", max_keypoints=None).extract(im)["keypoints"]) == 12 * 8


def test_caps_resize_maps_keypoints_back_by_hand(tiny_net):
    im = noise_texture(64, 96, 6)
    small = cv2.resize(im, (48, 32), interpolation=cv2.INTER_AREA)
    caps, native = CAPS(tiny_net, device="cpu", resize=48), CAPS(tiny_net, device="cpu")
    dense = caps.extract(im)  # the stride-4 grid of the 32 x 48 network input: x_resized = 1.5, 5.5, ..., 45.5
    assert len(dense["keypoints"]) == 12 * 8
    np.testing.assert_array_equal(dense["keypoints"][[0, 1, 12, -1]], [[3.5, 3.5], [11.5, 3.5], [3.5, 11.5],
                                                                      [91.5, 59.5]])
    np.testing.assert_allclose(dense["descriptors"], native.extract(small)["descriptors"], atol=1e-5)
    kp = np.array([[0, 0], [95, 63], [10.5, 20.25]], np.float32)
    mapped = np.array([[-0.25, -0.25], [47.25, 31.25], [5.0, 9.875]], np.float32)
    got = caps.extract(im, keypoints=kp)
    np.testing.assert_array_equal(got["keypoints"], kp)  # given points come back as given
    np.testing.assert_allclose(got["descriptors"], native.extract(small, keypoints=mapped)["descriptors"], atol=1e-5)
    with pytest.raises(ValueError, match="resize=0"):
        CAPS(tiny_net, device="cpu", resize=0)


def test_the_frame_search_matches_a_quarter_turned_image_at_its_frame(tiny_net):
    from capslight.features.frames import FRAME_DESCRIPTORS, match_best_frame
    from capslight.features.matcher_registry import NNMatcher, match_features

    img = noise_texture(120, 160, seed=3)
    turned = np.ascontiguousarray(np.rot90(img))  # a quarter turn counter-clockwise on screen, 160 x 120
    caps = CapsMethod(caps=CAPS(tiny_net, device="cpu"), max_keypoints=200, frame_rotations_deg=[0, 90, -90],
                      frame_scales=[1])
    assert caps.frames.tolist() == [[0, 1], [90, 1], [-90, 1]] and "frames" in caps.config()
    assert caps.config()["frame_select_ratio"] == 0.8  # the rule is part of the cache key
    f0, f1 = caps.extract(img), caps.extract(turned)
    fd = f1[FRAME_DESCRIPTORS]
    assert fd.dtype == np.float16 and fd.shape == (len(f1["keypoints"]), 3, f1["descriptors"].shape[1])
    np.testing.assert_allclose(fd[:, 0].astype(np.float32), f1["descriptors"], atol=1e-3)
    # turning the turned image back (-90) is the frame that matches: its descriptors are the original image's;
    # turning the original by +90 is the same relative frame from image 0's side
    _, at, counts = match_best_frame(f0["descriptors"], f1["descriptors"], NNMatcher()._match,
                                     frames1=fd)
    assert at == (0, 2) and counts[2] == counts.max(), counts
    _, at_back, _ = match_best_frame(f1["descriptors"], f0["descriptors"], NNMatcher()._match,
                                     frames0=fd)
    assert at_back == (2, 0)
    _, at_both, counts = match_best_frame(f0["descriptors"], f1["descriptors"], NNMatcher()._match,
                                          frames0=f0[FRAME_DESCRIPTORS], frames1=fd)
    assert at_both in ((0, 2), (1, 0)) and len(counts) == 5
    m = match_features(f0, f1)  # the matcher runs the search when image 1 has frames
    plain = match_features(*({k: v for k, v in f.items() if k != FRAME_DESCRIPTORS} for f in (f0, f1)))
    # the matches index the unwarped keypoints: image pixel (x, y) is pixel (y, 159 - x) of the turned image
    p0, p1 = f0["keypoints"][m.indices[:, 0]], f1["keypoints"][m.indices[:, 1]]
    ok = np.linalg.norm(np.c_[p0[:, 1], 159 - p0[:, 0]] - p1, axis=1) <= 1.0
    q0, q1 = f0["keypoints"][plain.indices[:, 0]], f1["keypoints"][plain.indices[:, 1]]
    ok_plain = np.linalg.norm(np.c_[q0[:, 1], 159 - q0[:, 0]] - q1, axis=1) <= 1.0
    assert ok.mean() > 0.8 and ok.sum() > 2 * ok_plain.sum(), (ok.mean(), ok_plain.mean())
    np.testing.assert_array_equal(match_pair(f0, f1)["matches"], m.indices)  # the public API searches too
    with pytest.raises(ValueError, match="frame search"):
        caps.level("fine")
    with pytest.raises(ValueError, match="frame_scales=\\[\\] must be a non-empty"):  # not silently no search
        CapsMethod(caps=CAPS(tiny_net, device="cpu"), frame_scales=[])
    # one frame is no search: the features stay the paper's
    assert CapsMethod(caps=CAPS(tiny_net, device="cpu"), frame_rotations_deg=[0], frame_scales=[1]).frames is None


def test_export_with_the_frame_search_matches_a_quarter_turned_photo(tiny_net, tmp_path, capsys):
    from capslight.features.export import main

    images = tmp_path / "images"
    images.mkdir()
    img = noise_texture(120, 160, seed=3)
    cv2.imwrite(str(images / "a.png"), img)
    cv2.imwrite(str(images / "turned.png"), np.ascontiguousarray(np.rot90(img)))
    (tmp_path / "pairs.txt").write_text("a.png turned.png\n")
    torch.save({"state_dict": {f"net.{k}": v for k, v in tiny_net.state_dict().items()},
                "hyper_parameters": {"cfg": {"model": MODEL_CFG}}}, tmp_path / "m.ckpt")
    base = [f"images={images}", "method=caps", f"ckpt={tmp_path / 'm.ckpt'}", "max_keypoints=200",
            f"pairs={tmp_path / 'pairs.txt'}"]
    exact = {}
    for name, extra in (("plain", []), ("frames", ["frame_rotations=0,90,-90", "frame_scales=1"])):
        main(base + [f"output={tmp_path}/{name}_f.h5", f"matches={tmp_path}/{name}_m.h5"] + extra)
        with h5py.File(tmp_path / f"{name}_f.h5") as f, h5py.File(tmp_path / f"{name}_m.h5") as m:
            assert set(f["a.png"]) == {"keypoints", "descriptors", "scores", "image_size"}  # no frame arrays
            k0, k1, m0 = f["a.png/keypoints"][()], f["turned.png/keypoints"][()], m["a.png/turned.png/matches0"][()]
            if name == "frames":  # features.h5 holds the images as they are, equal to the plain export's
                with h5py.File(tmp_path / "plain_f.h5") as g:
                    np.testing.assert_array_equal(f["a.png/descriptors"][()], g["a.png/descriptors"][()])
        ok = m0 >= 0
        # pixel (x, y) of the image is pixel (y, 159 - x) of the turned one
        err = np.linalg.norm(np.c_[k0[ok, 1], 159 - k0[ok, 0]] - k1[m0[ok]], axis=1)
        exact[name] = int((err <= 1.0).sum())
        if name == "frames":
            assert (err <= 1.0).mean() > 0.8
    assert exact["frames"] > 2 * exact["plain"], exact
    assert_extract_refuses([*base, "frame_rotations=0,90"], (
        (["method=sift"], "apply to method=caps, not sift"),
        (["pairs=", "matches="], "need pairs and matches"),
        (["frame_scales=1,x"], "bad value for frame_scales (list[float] | None)")), tmp_path, capsys)


def test_cli_frame_search_runs_gets_its_own_cache_and_names_bad_values(tiny_hpatches, tiny_net, tmp_path):
    ckpt = {"state_dict": {f"net.{k}": v for k, v in tiny_net.state_dict().items()},
            "hyper_parameters": {"cfg": {"model": MODEL_CFG}}}
    torch.save(ckpt, tmp_path / "m.ckpt")
    base = [f"benchmark.root={tiny_hpatches}", "method=caps", f"ckpt={tmp_path / 'm.ckpt'}",
            f"cache.dir={tmp_path / 'cache'}", "progress=false", "plots=false", "method.max_keypoints=100"]
    runs = run_eval_variants(base, {"plain": [], "frames": ["method.frame_rotations_deg=[0,90]",
                                                            "method.frame_scales=[1,2]"]}, tmp_path)
    results = {name: r["caps"] for name, r in runs.items()}
    assert len(list((tmp_path / "cache" / "hpatches").glob("caps-*"))) == 2  # the frames are part of the key
    assert json.loads((tmp_path / "frames" / "results.json").read_text())["config"]["method"]["frame_scales"] == [1, 2]
    assert results["frames"]["num_pairs"] == results["plain"]["num_pairs"]
    assert "caps: test-time frame search over 4 frames" in (tmp_path / "frames" / "results.md").read_text()
    assert "frame search" not in (tmp_path / "plain" / "results.md").read_text()
    assert_eval_refuses(base, (
        (["method.frame_scales=[0]"], r"method.frame_scales=\[0(\.0)?\]"),
        (["method.frame_rotations_deg=[]"], r"method.frame_rotations_deg=\[\] must be a non-empty"),
        (["method.frame_rotations_deg=[0,90]", "matcher=lightglue"], "matcher=lightglue")))


def test_the_shards_benchmark_searches_frames_and_pck_refuses_them(tiny_synth, tiny_hpatches, tiny_net, tmp_path,
                                                                     monkeypatch):
    from hydra import compose, initialize_config_dir

    import capslight.benchmarks.shard_pairs as shards_mod
    from capslight.benchmarks.cli import CONF_DIR, run_eval
    from capslight.benchmarks.shard_pairs import evaluate_shards

    shards = sorted((tiny_synth / "test").glob("*.h5"))
    plain = CapsMethod(caps=CAPS(tiny_net, device="cpu"))
    framed = CapsMethod(caps=CAPS(tiny_net, device="cpu"), frame_rotations_deg=[0, 90], frame_scales=[1, 0.5])
    searched, unsearched = [], []
    real = shards_mod.match_best_frame

    def spy(*a):
        (unsearched.append(a) if a[3] is None else searched.append(a[3].shape))
        return real(*a)

    monkeypatch.setattr(shards_mod, "match_best_frame", spy)
    res = evaluate_shards(shards, {"plain": plain, "framed": framed}, max_pairs=2, num_keypoints=128, progress=False)
    # each pair was searched over its four frames per image, and scored; the plain method matched without frames
    assert len(searched) == 2 and all(s[1] == 4 for s in searched)
    assert len(unsearched) == 2 and all(a[4] is None for a in unsearched)
    assert res["methods"]["framed"]["num_matches"] > 0 and len(res["methods"]["framed"]["mma"]) == 3
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        bad = compose("eval", overrides=["benchmark=pck", f"benchmark.root={tiny_hpatches}", "method=caps",
                                         f"ckpt={tmp_path / 'x.ckpt'}", "method.frame_rotations_deg=[0,90]"])
    with pytest.raises(ValueError, match="benchmark=pck"):
        run_eval(bad)


def test_resizing_keeps_the_pixel_centre_convention():
    """The pyramid's image resize (bilinear, ``align_corners=False``) puts pixel ``x`` at ``(x + 0.5) s - 0.5``,
    which is what :func:`capslight.image.scale_points` does to the keypoints: a horizontal ramp whose value is the
    x coordinate reads, at each output pixel, that pixel's position mapped back to the input."""
    from capslight.image import scale_points

    ramp = torch.arange(40, dtype=torch.float64).expand(1, 1, 8, 40)
    for s in (1.5, 2.0):
        up = torch.nn.functional.interpolate(ramp, scale_factor=s, mode="bilinear", align_corners=False)
        xs = np.arange(2, up.shape[-1] - 3, dtype=np.float32)  # inside: no border clamping
        back = scale_points(np.stack([xs, np.zeros_like(xs)], 1), (1 / s, 1 / s))[:, 0]
        np.testing.assert_allclose(up[0, 0, 4, 2:-3].numpy(), back, atol=1e-5)


def test_descriptor_pyramid_describes_each_scale_and_fuses(tmp_path, tiny_net):
    """``scales``: a scale is the network on the bilinearly resized image at the mapped keypoints (computed by hand
    here), several are fused by ``CAPSNet.fuse_scales``, [1] is the one pass to the bit, keypoints are detected once
    at scale 1; the checkpoint's ``model.descriptor_scales`` is the default of CAPS and of the eval method, a
    method's ``scales`` overrides it without touching a shared CAPS and enters the cache key; bad scales are named."""
    from capslight.image import normalize, scale_points, to_tensor

    im = noise_texture(64, 96, 4)
    kp = np.array([[0, 0], [50.5, 30.25], [95, 63], [10, 40]], np.float32)
    base = CAPS(tiny_net, device="cpu")
    one = base.extract(im, keypoints=kp)["descriptors"]
    assert base.descriptor_scales == (1.0,)
    np.testing.assert_array_equal(base.with_scales([1.0]).extract(im, keypoints=kp)["descriptors"], one)
    x = normalize(to_tensor(im))[None]
    with torch.no_grad():
        by_hand = {}
        for s in (1.5, 2.0):
            size = (round(64 * s), round(96 * s))
            maps = tiny_net.features(torch.nn.functional.interpolate(x, size=size, mode="bilinear",
                                                                     align_corners=False))
            pts = torch.from_numpy(scale_points(kp, (size[1] / 96, size[0] / 64)))[None]
            by_hand[s] = tiny_net.describe(maps, pts, size)[0]
        np.testing.assert_allclose(base.with_scales([2.0]).extract(im, keypoints=kp)["descriptors"],
                                   by_hand[2.0].numpy(), atol=1e-6)
        want = tiny_net.fuse_scales([torch.from_numpy(one), by_hand[1.5], by_hand[2.0]]).numpy()
    pyramid = base.with_scales([1, 1.5, 2])
    got = pyramid.extract(im, keypoints=kp)
    np.testing.assert_allclose(got["descriptors"], want, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(got["descriptors"], axis=1), 1.0, atol=1e-5)
    np.testing.assert_array_equal(got["keypoints"], kp)
    detected = pyramid.extract(im, keypoints="sift", max_keypoints=30)
    once = base.extract(im, keypoints="sift", max_keypoints=30)["keypoints"]
    np.testing.assert_array_equal(detected["keypoints"], once)
    # the checkpoint's pyramid is the default; a method's overrides it and enters the cache key
    sd = {f"net.{k}": v for k, v in tiny_net.state_dict().items()}
    model = {**MODEL_CFG, "descriptor_scales": [1, 1.5, 2]}
    torch.save({"state_dict": sd, "hyper_parameters": {"cfg": {"model": model}}}, tmp_path / "p.ckpt")
    from_ckpt = CAPS.from_checkpoint(tmp_path / "p.ckpt", device="cpu")
    assert from_ckpt.descriptor_scales == (1.0, 1.5, 2.0)
    np.testing.assert_allclose(from_ckpt.extract(im, keypoints=kp)["descriptors"], want, atol=1e-6)
    method = CapsMethod(caps=base, scales=[1, 1.5, 2])
    assert base.scales is None and base.descriptor_scales == (1.0,)  # the shared CAPS is left alone
    np.testing.assert_allclose(method.describe(im, kp), want, atol=1e-6)
    assert method._config()["scales"] == [1.0, 1.5, 2.0] and "scales" not in CapsMethod(caps=base)._config()
    by_scale = method.describe_scales(im, kp)
    assert sorted(by_scale) == [1.0, 1.5, 2.0]
    np.testing.assert_allclose(by_scale[1.0], one, atol=1e-6)
    np.testing.assert_allclose(by_scale[2.0], by_hand[2.0].numpy(), atol=1e-6)
    np.testing.assert_allclose(method.one_pass().describe(im, kp), one, atol=1e-6)
    resized = CapsMethod(caps=base, scales=[1, 2], resize=48)  # the view follows the method's resize
    np.testing.assert_allclose(resized.one_pass().describe(im, kp), CapsMethod(caps=base, resize=48).describe(im, kp),
                               atol=1e-6)
    # a pyramid without scale 1 runs no scale-1 pass (unless the dense maps are asked for); return_scales adds
    # each scale's own descriptors without changing the fused ones
    calls = []
    features = tiny_net.features
    tiny_net.features = lambda x: calls.append(tuple(x.shape[-2:])) or features(x)
    try:
        no_one = base.with_scales([1.5, 2]).extract(im, keypoints=kp, return_scales=True)
        assert calls == [(96, 144), (128, 192)]
        np.testing.assert_allclose(no_one["descriptors_by_scale"][2.0], by_hand[2.0].numpy(), atol=1e-6)
        np.testing.assert_allclose(no_one["descriptors"], tiny_net.fuse_scales([by_hand[1.5], by_hand[2.0]]).numpy(),
                                   atol=1e-6)
        calls.clear()
        dense = base.with_scales([1.5, 2]).extract(im, keypoints=kp, return_dense=True)
        assert calls == [(64, 96), (96, 144), (128, 192)] and "descriptors_by_scale" not in dense
        assert dense["dense"]["fine"].shape[-2:] == (16, 24)
    finally:
        del tiny_net.features  # the instance attribute: the class's method again
    for bad in ([], [0], [1, 1], [1, float("nan")], [-2]):
        with pytest.raises(ValueError, match="method.scales"):
            CapsMethod(caps=base, scales=bad)
        with pytest.raises(ValueError, match="scales"):
            CAPS(tiny_net, device="cpu", scales=bad)


def test_a_pyramid_adds_the_one_pass_row(tiny_synth, tiny_net, monkeypatch):
    """With a descriptor pyramid, the post-training evaluation adds ``caps[1x]``: a view of the pyramid's scale 1
    that costs no forward pass and scores what a separate one-pass method scores (its own method when the pyramid
    lacks scale 1)."""
    from capslight.benchmarks.shard_pairs import evaluate_shards
    from capslight.training.evaluate import _caps_methods

    rows = _caps_methods(CAPS(tiny_net, device="cpu", scales=[1, 2]), per_level=True)
    assert set(rows) == {"caps", "caps[coarse]", "caps[fine]", "caps[1x]"}
    assert set(_caps_methods(CAPS(tiny_net, device="cpu", scales=[1, 2]), per_level=False)) == {"caps", "caps[1x]"}
    no_one = _caps_methods(CAPS(tiny_net, device="cpu", scales=[1.5, 2]), per_level=False)["caps[1x]"]
    assert no_one.caps.descriptor_scales == (1.0,)
    with pytest.raises(ValueError, match="needs scale 1"):
        CapsMethod(caps=CAPS(tiny_net, device="cpu", scales=[1.5, 2])).one_pass()
    calls = []
    features = tiny_net.features
    monkeypatch.setattr(tiny_net, "features", lambda x: calls.append(x.shape) or features(x))
    shards = sorted((tiny_synth / "test").glob("*.h5"))
    res = evaluate_shards(shards, rows, max_pairs=3, num_keypoints=128, progress=False)["methods"]
    assert len(calls) == 2 * len(distinct_images(shards[0], 3))  # two scales per image, every row a view
    monkeypatch.undo()
    alone = evaluate_shards(shards, {"caps": CapsMethod(caps=CAPS(tiny_net, device="cpu"))}, max_pairs=3,
                            num_keypoints=128, progress=False)["methods"]["caps"]
    assert res["caps[1x]"]["mma"] == pytest.approx(alone["mma"])
    assert res["caps[1x]"]["num_matches"] == alone["num_matches"]
    assert res["caps"]["mma"] != alone["mma"]


def test_views_cost_no_forward_pass_with_resize(tiny_net, monkeypatch):
    """With ``method.resize`` set, the level, weight and one-pass views still read their parent's one extraction of
    an image (two scales: two network passes), on the resized image, and each equals the method it stands for."""
    caps = CAPS(tiny_net, device="cpu", scales=[1, 2])
    img = np.random.default_rng(0).integers(0, 256, (64, 96, 3), dtype=np.uint8)
    kp = np.array([[10.0, 10.0], [50.0, 30.0], [80.0, 60.0]], np.float32)
    m = CapsMethod(caps=caps, resize=48)
    views = {"coarse": m.level("coarse"), "fine": m.level("fine"), "1x": m.one_pass(), "w=1": m.reweighted(1.0)}
    calls = []
    features = tiny_net.features
    monkeypatch.setattr(tiny_net, "features", lambda x: calls.append(tuple(x.shape[-2:])) or features(x))
    desc = m.describe(img, kp)
    got = {k: v.describe(img, kp) for k, v in views.items()}
    assert sorted(calls) == [(32, 48), (64, 96)]  # scale 1 of the image resized to 48 px, and scale 2
    monkeypatch.undo()
    alone = {"coarse": CapsMethod(caps=caps, resize=48, levels=["coarse"]),
             "fine": CapsMethod(caps=caps, resize=48, levels=["fine"]),
             "1x": CapsMethod(caps=caps, resize=48, scales=[1]),
             "w=1": CapsMethod(caps=caps, resize=48, coarse_weight=1.0)}
    np.testing.assert_allclose(desc, CapsMethod(caps=caps, resize=48).describe(img, kp), atol=1e-6)
    for k, method in alone.items():
        np.testing.assert_allclose(got[k], method.describe(img, kp), atol=1e-5, err_msg=k)


def test_eval_and_export_name_bad_scales(tiny_hpatches, tmp_path, tiny_net, capsys):
    from hydra import compose, initialize_config_dir

    from capslight.benchmarks.cli import CONF_DIR, run_eval
    from capslight.features.export import main

    torch.save({"state_dict": {f"net.{k}": v for k, v in tiny_net.state_dict().items()},
                "hyper_parameters": {"cfg": {"model": MODEL_CFG}}}, tmp_path / "m.ckpt")
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        bad = compose("eval", overrides=[f"benchmark.root={tiny_hpatches}", "method=caps", "method.scales=[1,0]",
                                         f"ckpt={tmp_path / 'm.ckpt'}"])
    with pytest.raises(ValueError, match=r"method.scales=\[1.0, 0.0\]"):
        run_eval(bad)
    with pytest.raises(SystemExit):
        main([f"images={tiny_hpatches / 'v_tex'}", f"output={tmp_path / 'f.h5'}", "method=sift", "scales=[1,2]"])
    assert "scales applies to method=caps, not sift" in capsys.readouterr().err
    assert not (tmp_path / "f.h5").exists()
