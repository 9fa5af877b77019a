"""The embedded synthetic dataset: exact geometry, photometric consistency, determinism, resumable build."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from capslight.data.dataset import PosePairDataset, gt_from_depth
from capslight.data.shards import ShardReader
from capslight.data.synth import SPLIT_PHOTOS, build_synth_dataset, load_photo
from capslight.geometry import epipolar_lines, fundamental_from_pose, point_line_distance, sample_at_pixels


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
