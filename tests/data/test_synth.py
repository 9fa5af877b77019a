"""The embedded synthetic dataset: exact geometry, photometric consistency, determinism, resumable build, and the
generator levers (in-plane roll, scale change, exposure, procedural textures, pairs per scene)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from capslight.data.cli import main as data_main
from capslight.data.dataset import PosePairDataset, gt_from_depth
from capslight.data.shards import ShardReader, rotation_angle_deg
from capslight.data.synth import (
    PROCEDURAL_BANK_SIZE,
    SPLIT_PHOTOS,
    SynthOptions,
    build_synth_dataset,
    load_photo,
    procedural_names,
    procedural_texture,
    render_view,
    roll_and_zoom,
    sample_camera,
    sample_scene,
)
from capslight.geometry import epipolar_lines, fundamental_from_pose, point_line_distance, sample_at_pixels
from capslight.keypoints.sift import detect_sift


def test_split_photos_are_bundled_and_disjoint():
    import skimage.data

    seen = set()
    for split, names in SPLIT_PHOTOS.items():
        assert not seen & set(names), split
        seen |= set(names)
        for n in names:
            assert (Path(skimage.data.data_dir) / n).is_file(), n  # in the wheel, not a pooch download
            img = load_photo(n)
            assert img.ndim == 3 and img.shape[2] == 3 and img.std() > 0.02, n


def test_tiny_build_layout(tiny_synth):
    summary = json.loads((tiny_synth / ".complete").read_text())
    for split in ("train", "val", "test"):
        shards = sorted((tiny_synth / split).glob("*.h5"))
        assert shards, split
        assert summary["splits"][split]["pairs"] == 8
        r = ShardReader(shards[0])
        assert r.attrs["split"] == split
        assert json.loads(r.attrs["photos"]) == list(SPLIT_PHOTOS[split])
        for i in range(len(r)):
            p = r.pair(i)
            assert 0 <= p["rotation_deg"] <= 60 and 0.2 <= p["overlap"] <= 1
            assert r.depth(p["image0"]).shape == (240, 320)
            kp = r.keypoints(p["image0"])
            assert 0 < len(kp) <= 1024


def _pairs(root, split="train"):
    r = ShardReader(next((root / split).glob("*.h5")))
    for i in range(len(r)):
        p = r.pair(i)
        c0, c1 = r.camera(p["image0"]), r.camera(p["image1"])
        yield (r.image(p["image0"]), r.image(p["image1"]), r.depth(p["image0"]), r.depth(p["image1"]), c0, c1,
               r.keypoints(p["image0"]))


def test_gt_satisfies_epipolar_constraint_of_stored_poses(tiny_synth):
    """Depth-based correspondences lie on the epipolar lines of F(K, pose) to far below 0.5 px."""
    worst = []
    for _, _, d0, d1, c0, c1, kp in _pairs(tiny_synth):
        T01 = c1["T_w2c"] @ np.linalg.inv(c0["T_w2c"])
        gt, ok = gt_from_depth(kp, d0, d1, c0["K"], c1["K"], T01)
        assert ok.sum() > 20
        F = fundamental_from_pose(torch.from_numpy(c0["K"])[None], torch.from_numpy(c1["K"])[None],
                                  torch.from_numpy(T01)[None])
        d = point_line_distance(torch.from_numpy(gt[ok]).double()[None],
                                epipolar_lines(F, torch.from_numpy(kp[ok]).double()[None]))
        worst.append(float(d.max()))
    assert max(worst) < 0.05, worst


def _ncc(a, b):
    a = a - a.mean(1, keepdims=True)
    b = b - b.mean(1, keepdims=True)
    return (a * b).sum(1) / np.sqrt((a * a).sum(1) * (b * b).sum(1) + 1e-12)


def _gray_at(img, xy):
    """Bilinear grey value at pixel coordinates ``(M, 2)`` (capslight's sampling convention)."""
    g = torch.from_numpy(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(np.float32))[None, None]
    return sample_at_pixels(g, torch.from_numpy(np.asarray(xy, np.float32))[None], img.shape[:2])[0, :, 0].numpy()


@pytest.mark.parametrize("photometric", [False, True])
def test_reprojection_lands_on_the_same_texture(tmp_path, photometric):
    """Each pixel of a 7x7 patch around a keypoint is reprojected with depth + pose into view 1; the sampled
    intensities correlate with the patch (the same texture), while a shuffled pairing does not."""
    root = tmp_path / "s"
    build_synth_dataset(root, seed=3, splits={"train": 6}, photometric=photometric, progress=False)
    offs = np.stack(np.meshgrid(np.arange(-3, 4), np.arange(-3, 4)), -1).reshape(-1, 2).astype(np.float32)
    ncc_true, ncc_rand, absdiff = [], [], []
    rng = np.random.default_rng(0)
    for im0, im1, d0, d1, c0, c1, kp in _pairs(root):
        T01 = c1["T_w2c"] @ np.linalg.inv(c0["T_w2c"])
        kp = kp[(kp.min(1) > 4) & (kp[:, 0] < 315) & (kp[:, 1] < 235)]
        pts = (kp[:, None] + offs[None]).reshape(-1, 2)
        gt, ok = gt_from_depth(pts, d0, d1, c0["K"], c1["K"], T01)
        ok = ok.reshape(len(kp), -1).all(1)  # the whole patch is visible in view 1
        p0 = _gray_at(im0, pts).reshape(len(kp), -1)[ok]
        p1 = _gray_at(im1, gt).reshape(len(kp), -1)[ok]
        ncc_true.append(_ncc(p0, p1))
        ncc_rand.append(_ncc(p0, p1[rng.permutation(len(p1))]))
        absdiff.append(np.abs(p0 - p1).mean(1))
    t, rnd = np.concatenate(ncc_true), np.concatenate(ncc_rand)
    assert len(t) > 100
    print(f"photometric={photometric}: median NCC {np.median(t):.3f} (shuffled {np.median(rnd):.3f}), "
          f"median abs diff {np.median(np.concatenate(absdiff)):.2f}")
    # Blur, noise and gamma of the photometric changes lower the correlation, but not to chance.
    assert np.median(t) > (0.75 if photometric else 0.9) and np.median(rnd) < 0.2, (np.median(t), np.median(rnd))
    if not photometric:  # same lighting in both views: the intensity itself agrees (up to JPEG and resampling)
        assert np.median(np.concatenate(absdiff)) < 10, np.median(np.concatenate(absdiff))


def test_deterministic_and_resumable(tmp_path):
    a = build_synth_dataset(tmp_path / "a", seed=5, splits={"val": 6}, pairs_per_shard=3, progress=False)
    # An interrupted build: one finished shard survives, a stale temp file is lying around, no marker.
    b_root = tmp_path / "b"
    build_synth_dataset(b_root, seed=5, splits={"val": 6}, pairs_per_shard=3, progress=False)
    (b_root / "val" / "val_001.h5").unlink()
    (b_root / "val" / "val_001.h5.tmp").write_bytes(b"partial")
    (b_root / ".complete").unlink()
    b = build_synth_dataset(b_root, seed=5, splits={"val": 6}, pairs_per_shard=3, progress=False)
    assert b["shards_skipped"] == 1 and a["shards_skipped"] == 0
    assert (b_root / ".complete").is_file() and not (b_root / "val" / "val_001.h5.tmp").exists()
    for name in ("val_000.h5", "val_001.h5"):
        ra, rb = ShardReader(tmp_path / "a" / "val" / name), ShardReader(b_root / "val" / name)
        assert len(ra) == len(rb) == 3
        for j in range(ra.num_images):
            assert ra.encoded(j) == rb.encoded(j)
            np.testing.assert_array_equal(ra.camera(j)["T_w2c"], rb.camera(j)["T_w2c"])
    c = build_synth_dataset(tmp_path / "c", seed=6, splits={"val": 3}, pairs_per_shard=3, progress=False)
    assert c["splits"]["val"]["pairs"] == 3
    rc = ShardReader(tmp_path / "c" / "val" / "val_000.h5")
    assert rc.encoded(0) != ShardReader(tmp_path / "a" / "val" / "val_000.h5").encoded(0)


def test_dataset_over_synth_has_contract_shapes(tiny_synth):
    ds = PosePairDataset(tiny_synth / "train", image_size=(96, 128), num_queries=64, augment=True)
    b = ds[3]
    assert b["image0"].shape == (3, 96, 128) and b["query0"].shape == (64, 2)
    assert b["has_gt"].item() and b["gt_mask"].any() and b["query_mask"].all()
    d = point_line_distance(b["gt1"][None].double(), epipolar_lines(b["F"][None].double(),
                                                                    b["query0"][None].double()))[0]
    assert float(d[b["gt_mask"]].max()) < 0.1


# ------------------------------------------------------------------------------------------ generator levers
def _project(K, T, X):
    """Pixels ``(M, 2)`` and camera z ``(M,)`` of world points ``X (M, 3)``."""
    Xc = X @ T[:3, :3].T + T[:3, 3]
    x = Xc @ K.T
    return x[:, :2] / x[:, 2:], Xc[:, 2]


def test_rolled_and_zoomed_pair_ground_truth_maps_known_points():
    """Points sampled on the scene's planes, projected into a rolled + zoomed pair: the depth + pose ground truth
    of view 0 sends each to its projection in view 1 to < 0.1 px; the roll is part of the stored rotation."""
    rng = np.random.default_rng(11)
    hw = (240, 320)
    scene = sample_scene(rng, SPLIT_PHOTOS["train"])
    K0, T0, where = sample_camera(rng, scene, hw)
    K1, T1, _ = sample_camera(rng, scene, hw, near=where)
    K0r, T0r = roll_and_zoom(K0, T0, -30.0, 0.8)
    K1r, T1r = roll_and_zoom(K1, T1, 70.0, 1.5)
    # the roll turns the camera about its optical axis only: same centre, rotation angle = the roll
    np.testing.assert_allclose(-T1r[:3, :3].T @ T1r[:3, 3], -T1[:3, :3].T @ T1[:3, 3], atol=1e-12)
    np.testing.assert_allclose(T1r[:3, :3][2], T1[:3, :3][2], atol=1e-12)
    assert abs(rotation_angle_deg(T1r[:3, :3] @ T1[:3, :3].T) - 70.0) < 1e-9
    assert K1r[0, 0] == pytest.approx(1.5 * K1[0, 0]) and K1r[0, 2] == K1[0, 2]
    _, d0 = render_view(scene, K0r, T0r, hw)
    _, d1 = render_view(scene, K1r, T1r, hw)
    X = np.concatenate([p.origin + rng.uniform(0, 1, (4000, 1)) * p.a + rng.uniform(0, 1, (4000, 1)) * p.b
                        for p in scene.planes])
    plane = np.repeat(np.arange(len(scene.planes)), 4000)
    x0, z0 = _project(K0r, T0r, X)
    x1, z1 = _project(K1r, T1r, X)
    inside = (z0 > 0) & (x0.min(1) >= 1) & (x0[:, 0] <= hw[1] - 2) & (x0[:, 1] <= hw[0] - 2)
    x0, x1, z0, plane = x0[inside], x1[inside], z0[inside], plane[inside]
    # visible in view 0 and not at an edge or crease: the four depth neighbours are the point's own plane (its
    # depth along their rays, the renderer's exact intersection)
    ij = np.floor(x0).astype(int)
    C0 = -T0r[:3, :3].T @ T0r[:3, 3]
    normal = np.stack([scene.planes[k].normal for k in plane])
    offset = np.einsum("md,md->m", normal, np.stack([scene.planes[k].origin for k in plane]) - C0)
    keep = np.ones(len(x0), bool)
    for a in (0, 1):
        for b in (0, 1):
            pix = np.stack([ij[:, 0] + b, ij[:, 1] + a, np.ones(len(ij))], 1)
            rays = pix @ np.linalg.inv(K0r).T @ T0r[:3, :3]  # world directions with unit camera z
            z_plane = offset / np.einsum("md,md->m", rays, normal)
            keep &= np.abs(d0[ij[:, 1] + a, ij[:, 0] + b] - z_plane) < 1e-4 * z_plane
    gt, ok = gt_from_depth(x0[keep].astype(np.float32), d0, d1, K0r, K1r, T1r @ np.linalg.inv(T0r))
    assert ok.sum() > 200
    err = np.linalg.norm(gt[ok] - x1[keep][ok], axis=1)
    assert err.max() < 0.1, err.max()
    # the pair really is rotated and scaled: the matches are not a translation of the queries
    assert rotation_angle_deg(T1r[:3, :3] @ T0r[:3, :3].T) > 60


def test_inplane_build_stores_the_full_rotation(tmp_path):
    opts = SynthOptions(max_inplane_deg=90.0, scale_range=(0.7, 1.4))
    s = build_synth_dataset(tmp_path / "r", seed=1, splits={"train": 12}, progress=False, options=opts)
    assert s["generator_options"] == {"max_inplane_deg": 90.0, "scale_range": [0.7, 1.4]}
    r = ShardReader(next((tmp_path / "r" / "train").glob("*.h5")))
    assert json.loads(r.attrs["generator_options"]) == s["generator_options"]
    rots = []
    for i in range(len(r)):
        p = r.pair(i)
        R0, R1 = r.camera(p["image0"])["T_w2c"][:3, :3], r.camera(p["image1"])["T_w2c"][:3, :3]
        assert p["rotation_deg"] == pytest.approx(rotation_angle_deg(R1 @ R0.T), abs=1e-4)
        rots.append(p["rotation_deg"])
    # the 60-degree filter applies to the viewpoint change, the stored angle includes the roll
    assert max(rots) > 60, rots
    fx = [r.camera(j)["K"][0, 0] for j in range(r.num_images)]
    assert max(fx) / min(fx) > 1.2  # the focal factor varies (default: f in [0.7, 1.05] w = 224..336 px)


@pytest.mark.parametrize("photometric", [False, True])
def test_exposure_lever_changes_only_the_brightness(tmp_path, photometric):
    """exposure_range keeps every scene, camera, pair and depth of the default build (it draws from the levers'
    stream); each view's pixels are its default render times one factor in the range: exactly so without the
    photometric chain (up to JPEG and clipping), and darker on average with it (the factor comes before the gamma)."""
    kw = dict(seed=2, splits={"train": 6}, photometric=photometric, progress=False)
    build_synth_dataset(tmp_path / "d", **kw)
    s = build_synth_dataset(tmp_path / "e", options=SynthOptions(exposure_range=(0.25, 1.0)), **kw)
    assert s["generator_options"] == {"exposure_range": [0.25, 1.0]}
    rd, re_ = (ShardReader(next((tmp_path / n / "train").glob("*.h5"))) for n in ("d", "e"))
    assert json.loads(re_.attrs["generator_options"]) == s["generator_options"]
    assert len(rd) == len(re_) == 6 and rd.num_images == re_.num_images
    for i in range(len(rd)):
        assert rd.pair(i) == re_.pair(i)
    factors = []
    for j in range(rd.num_images):
        cd, ce = rd.camera(j), re_.camera(j)
        np.testing.assert_array_equal(cd["K"], ce["K"])
        np.testing.assert_array_equal(cd["T_w2c"], ce["T_w2c"])
        np.testing.assert_array_equal(rd.depth(j), re_.depth(j))
        a, b = rd.image(j).astype(np.float64), re_.image(j).astype(np.float64)
        if photometric:
            factors.append(b.mean() / a.mean())
            continue
        m = (a > 20) & (a < 250)  # away from JPEG's noise floor and from saturation
        f = (a[m] * b[m]).sum() / (a[m] ** 2).sum()  # least-squares factor of this view
        assert np.median(np.abs(b[m] - f * a[m])) < 2.0, j  # one factor explains the whole view
        factors.append(f)
    factors = np.array(factors)
    if photometric:  # gamma 0.65-1.5 after the factor: darker, by less than the factor on a dark gamma
        assert (factors < 1.02).all() and factors.min() < 0.7, factors
    else:
        assert (factors > 0.25 - 0.02).all() and (factors < 1.0 + 0.02).all(), factors
        assert factors.max() / factors.min() > 1.5, factors  # it varies per view: pairs see a brightness change


def test_default_options_change_nothing():
    assert SynthOptions().changed() == {}
    assert SynthOptions().sources("val") == (SPLIT_PHOTOS["val"], ())


@pytest.mark.parametrize("bad, key", [({"max_inplane_deg": 200}, "max_inplane_deg"),
                                      ({"scale_range": (2.0, 1.0)}, "scale_range"),
                                      ({"exposure_range": (0.0, 1.0)}, "exposure_range"),
                                      ({"textures": "fractal"}, "textures"),
                                      ({"max_pairs_per_scene": 0}, "max_pairs_per_scene")])
def test_bad_options_name_the_option(bad, key):
    with pytest.raises(ValueError, match=key):
        SynthOptions(**bad)


def test_cli_bad_textures_exits_naming_it(tmp_path, capsys):
    assert data_main(["synth", f"out={tmp_path / 'x'}", "pairs=8", "textures=fractal"]) == 1
    assert "textures" in capsys.readouterr().err
    assert data_main(["synth", f"out={tmp_path / 'x'}", "scale_range=2"]) == 2
    assert data_main(["synth", f"out={tmp_path / 'x'}", "pairs=8", "exposure_range=0,1"]) == 1
    assert "exposure_range" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()  # refused before anything is written


def test_cli_builds_only_the_splits_it_is_asked_for(tmp_path, capsys):
    """`splits=train` (the synth_large lever's build) writes the train split alone; an unknown split name exits 1
    naming it, before anything is written."""
    out = tmp_path / "large"
    assert data_main(["synth", f"out={out}", "pairs=4", "pairs_per_shard=4", "splits=train", "workers=1",
                      "keypoints=64"]) == 0
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["train"]
    assert len(list((out / "train").glob("*.h5"))) == 1
    assert set(json.loads((out / ".complete").read_text())["splits"]) == {"train"}
    bad = tmp_path / "bad"
    assert data_main(["synth", f"out={bad}", "pairs=4", "splits=train,tset"]) == 1
    assert "splits: unknown split(s) ['tset']" in capsys.readouterr().err
    assert not bad.exists()


def test_procedural_textures_deterministic_disjoint_and_textured():
    """Every bank texture is a pure function of its name; the splits' banks are disjoint; a 240 x 320 view of
    each (a random crop, resized) gives SIFT enough keypoints."""
    names = {s: set(procedural_names(s)) for s in PROCEDURAL_BANK_SIZE}
    assert not names["train"] & names["val"] and not names["train"] & names["test"] and not names["val"] & names["test"]
    a = procedural_texture("proc/train/005").copy()
    procedural_texture.cache_clear()
    np.testing.assert_array_equal(a, procedural_texture("proc/train/005"))
    assert a.shape == (512, 512, 3) and a.dtype == np.float32 and 0 <= a.min() and a.max() <= 1
    # textures of different splits with the same index differ (split is part of the seed)
    assert np.abs(procedural_texture("proc/val/005") - a).mean() > 0.05
    rng = np.random.default_rng(0)
    counts = []
    for n in sorted(set().union(*names.values())):
        t = procedural_texture(n)
        y, x = rng.integers(0, 512 - 240), rng.integers(0, 512 - 320)
        img = (t[y:y + 240, x:x + 320] * 255 + 0.5).astype(np.uint8)
        counts.append(len(detect_sift(img, 1024)))
    assert min(counts) >= 150, sorted(counts)[:5]
    with pytest.raises(ValueError, match="proc/"):
        procedural_texture("proc/holdout/001")


def test_procedural_build_is_deterministic_textured_and_split_disjoint(tmp_path):
    opts = SynthOptions(textures="procedural", max_pairs_per_scene=2)
    splits = {"train": 4, "val": 2, "test": 2}
    a = build_synth_dataset(tmp_path / "a", seed=2, splits=splits, progress=False, options=opts)
    build_synth_dataset(tmp_path / "b", seed=2, splits=splits, progress=False, options=opts)
    pools, counts = {}, []
    for split in splits:
        ra = ShardReader(next((tmp_path / "a" / split).glob("*.h5")))
        rb = ShardReader(next((tmp_path / "b" / split).glob("*.h5")))
        assert json.loads(ra.attrs["photos"]) == []
        pools[split] = set(json.loads(ra.attrs["procedural_textures"]))
        assert pools[split] == set(procedural_names(split))
        assert ra.num_images == rb.num_images
        for j in range(ra.num_images):
            assert ra.encoded(j) == rb.encoded(j)
        # rendered views of procedural scenes give SIFT keypoints like the photographs' (stored, at most 1024; the
        # default build's median is about 300, with far, blurred views far below)
        counts += [len(ra.keypoints(j)) for j in range(ra.num_images)]
        # at most 2 pairs per scene: more scenes than the default's up to 15
        assert len({ra.pair(i)["scene"] for i in range(len(ra))}) >= len(ra) / 2
    assert np.median(counts) >= 150, counts
    assert not pools["train"] & pools["val"] and not pools["train"] & pools["test"] and not pools["val"] & pools["test"]
    assert a["splits"]["train"]["procedural_textures"] == PROCEDURAL_BANK_SIZE["train"]
    # mixed: photographs and procedural textures of the split, still disjoint from the other splits
    m = SynthOptions(textures="mixed")
    assert m.sources("test") == (SPLIT_PHOTOS["test"], procedural_names("test"))
