"""PosePairDataset / PosePairDataModule: analytic geometry, determinism across workers, bad data, no preloading."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch
import torchvision.transforms.v2.functional as TF
from omegaconf import OmegaConf

from capslight.config import TrainConfig
from capslight.data.datamodule import PosePairDataModule
from capslight.data.dataset import (
    BadDataError,
    PosePairDataset,
    gt_from_depth,
    lines_cross_image,
    sample_queries,
)
from capslight.data.shards import ShardReader
from capslight.data.transforms import color_jitter
from capslight.geometry import epipolar_lines, fundamental_from_pose
from tests.conftest import break_shard

CONTRACT_KEYS = {"image0", "image1", "K0", "K1", "T_0to1", "F", "query0", "query_mask", "gt1", "gt_mask", "has_gt",
                 "scene", "pair_id"}


def _cfg(root, **over):
    cfg = OmegaConf.structured(TrainConfig)
    cfg.data.root = str(root)
    for k, v in {"image_size": [96, 128], "num_queries": 48, "batch_size": 2, **over}.items():
        cfg.data[k] = v
    return cfg


def test_lines_cross_image_analytic():
    h, w = 10, 20
    lines = torch.tensor([
        [1.0, 0.0, -5.0],  # x = 5: crosses
        [1.0, 0.0, -25.0],  # x = 25: right of the image
        [0.0, 1.0, 0.5],  # y = -0.5: touches the top edge
        [0.0, 1.0, 0.6],  # y = -0.6: above
        [1.0, -1.0, 0.0],  # diagonal through the origin
        [0.0, 0.0, 1.0],  # degenerate
    ], dtype=torch.float64)
    assert lines_cross_image(lines, (h, w)).tolist() == [True, False, True, False, True, False]


def test_gt_from_depth_fronto_parallel_translation():
    """A plane at depth Z and a sideways camera shift b: the match is x - f b / Z (analytic disparity)."""
    h, w, f, Z, b = 40, 60, 50.0, 4.0, 0.4
    K = np.array([[f, 0, 29.5], [0, f, 19.5], [0, 0, 1]])
    depth = np.full((h, w), Z, np.float32)
    T = np.eye(4)
    T[0, 3] = -b  # camera 1 is b to the right of camera 0
    xy = np.array([[30.0, 20.0], [10.25, 5.5], [2.0, 3.0], [55.0, 30.0]])
    gt, ok = gt_from_depth(xy, depth, depth, K, K, T)
    d = f * b / Z  # 5 px
    np.testing.assert_allclose(gt[ok], xy[ok] - [d, 0], atol=1e-4)
    assert ok.tolist() == [True, True, False, True]  # x = 2 - 5 leaves image 1
    # Occlusion: view 1 sees something nearer at the projection.
    d1 = depth.copy()
    d1[:, :] = Z * 0.8
    _, ok2 = gt_from_depth(xy, depth, d1, K, K, T)
    assert not ok2.any()


def test_sample_queries_mix_and_pruning():
    rng = np.random.default_rng(0)
    K = torch.tensor([[50.0, 0, 31.5], [0, 50.0, 23.5], [0, 0, 1]], dtype=torch.float64)
    T = torch.eye(4, dtype=torch.float64)
    T[0, 3] = 1.0
    F = fundamental_from_pose(K[None], K[None], T[None])[0]
    kp = rng.uniform([0, 0], [63, 47], (300, 2)).astype(np.float32)
    q, m = sample_queries(rng, kp, F, (48, 64), 100, 0.9)
    assert q.shape == (100, 2) and m.all()
    from_kp = (np.abs(q[:, None] - kp[None]).sum(-1) == 0).any(1)
    assert from_kp.sum() == 90
    # Pure horizontal translation: lines are horizontal rows y = const, and all cross a same-size image 1...
    # ...but with a vertical shift of 60 px in image 1 no epipolar line crosses it: everything is masked.
    K1 = K.clone()
    K1[1, 2] += 200
    T2 = T.clone()
    T2[0, 3], T2[1, 3] = 0.0, 1.0
    F2 = fundamental_from_pose(K[None], K1[None], T2[None])[0]
    lines = epipolar_lines(F2[None], torch.from_numpy(q).double()[None])[0]
    q2, m2 = sample_queries(rng, kp, F2, (48, 64), 100, 0.9)
    assert m2.sum() == lines_cross_image(epipolar_lines(F2[None], torch.from_numpy(q2).double()[None])[0],
                                         (48, 64)).sum()
    assert lines.shape == (100, 3)


@pytest.mark.parametrize("op", ["brightness", "contrast", "saturation", "hue"])
def test_color_jitter_matches_torchvision(op):
    rng = np.random.default_rng(1)
    img = rng.uniform(0, 1, (16, 20, 3)).astype(np.float32)
    params = {"brightness": 0.0, "contrast": 0.0, "saturation": 0.0, "hue": 0.0, op: 0.4}
    out = color_jitter(img, np.random.default_rng(7), **params)
    f = np.random.default_rng(7).uniform(*((-0.4, 0.4) if op == "hue" else (0.6, 1.4)))
    fn = {"brightness": TF.adjust_brightness, "contrast": TF.adjust_contrast,
          "saturation": TF.adjust_saturation, "hue": TF.adjust_hue}[op]
    ref = fn(torch.from_numpy(img).permute(2, 0, 1), f).permute(1, 2, 0).numpy()
    np.testing.assert_allclose(out, ref, atol=2e-3)


def _batches(dm, n=3):
    out = []
    for i, b in enumerate(dm.train_dataloader()):
        out.append(b)
        if i + 1 == n:
            break
    return out


def test_datamodule_batches_contract_and_same_with_0_and_2_workers(tiny_synth):
    dm0 = PosePairDataModule(_cfg(tiny_synth, num_workers=0).data, seed=3)
    dm2 = PosePairDataModule(_cfg(tiny_synth, num_workers=2).data, seed=3)
    dm0.setup("fit")
    dm2.setup("fit")
    a, b = _batches(dm0), _batches(dm2)
    assert len(a) == len(b) == 3
    for x, y in zip(a, b):
        assert set(x) == CONTRACT_KEYS
        assert x["image0"].shape == (2, 3, 96, 128) and x["query0"].shape == (2, 48, 2)
        assert x["query_mask"].dtype == torch.bool and x["gt_mask"].dtype == torch.bool
        assert x["pair_id"] == y["pair_id"] and isinstance(x["scene"], list)
        for k in CONTRACT_KEYS - {"scene", "pair_id"}:
            torch.testing.assert_close(x[k], y[k], rtol=0, atol=0)
    # Another seed: another order and other queries.
    dm9 = PosePairDataModule(_cfg(tiny_synth).data, seed=9)
    c = _batches(dm9)
    assert [x["pair_id"] for x in c] != [x["pair_id"] for x in a] or not torch.equal(c[0]["query0"], a[0]["query0"])


def test_epoch_changes_samples_deterministically(tiny_synth):
    ds = PosePairDataset(tiny_synth / "train", image_size=(96, 128), num_queries=32, augment=True, seed=1)
    n = len(ds)
    e0, e1, e1b = ds[2], ds[n + 2], ds[(1, 2)]
    assert e0["pair_id"] == e1["pair_id"]
    assert not torch.equal(e0["query0"], e1["query0"]) and not torch.equal(e0["image0"], e1["image0"])
    torch.testing.assert_close(e1["query0"], e1b["query0"])
    torch.testing.assert_close(e1["image0"], e1b["image0"])


def test_val_loader_is_fixed_and_unaugmented(tiny_synth):
    dm = PosePairDataModule(_cfg(tiny_synth, max_val_pairs=5).data, seed=0)
    dm.setup("validate")
    assert len(dm.val_set) == 5 and not dm.val_set.augment
    a = [b["query0"] for b in dm.val_dataloader()]
    b = [b["query0"] for b in dm.val_dataloader()]
    assert sum(len(x) for x in a) == 5
    for x, y in zip(a, b):
        torch.testing.assert_close(x, y)


def _corrupt_copy(src_root, dst):
    """Copy the tiny train shard and break it: garbage bytes for image 0, a NaN pose for image 1."""
    dst.mkdir(parents=True)
    src = next((src_root / "train").glob("*.h5"))
    good = dst / "good.h5"
    bad = dst / "bad.h5"
    shutil.copy(src, good)
    shutil.copy(src, bad)
    break_shard(bad, image=0, garbage=b"\xff\xd8\xff garbage", nan_pose_at=(1, 0, 0))
    return good, bad


def test_bad_samples_are_replaced_counted_and_limited(tiny_synth, tmp_path):
    good, bad = _corrupt_copy(tiny_synth, tmp_path / "shards")
    r = ShardReader(bad)
    n_bad_pairs = sum(1 for i in range(len(r)) if {r.pair(i)["image0"], r.pair(i)["image1"]} & {0, 1})
    assert n_bad_pairs > 0
    ds = PosePairDataset([good, bad], image_size=(96, 128), num_queries=16, max_bad_fraction=0.5)
    items = [ds[i] for i in range(len(ds))]
    assert all(torch.isfinite(it["T_0to1"]).all() for it in items)
    assert ds.bad_samples >= n_bad_pairs and set(ds.bad_shards) == {"bad.h5"}
    # Same replacements every time (deterministic).
    again = PosePairDataset([good, bad], image_size=(96, 128), num_queries=16, max_bad_fraction=0.5)
    assert [again[i]["pair_id"] for i in range(len(ds))] == [it["pair_id"] for it in items]
    strict = PosePairDataset([good, bad], image_size=(96, 128), num_queries=16, max_bad_fraction=0.01)
    with pytest.raises(BadDataError, match="bad.h5") as ei:
        for i in range(len(strict)):
            strict[i]
    assert ei.value.shards == ["bad.h5"]


def test_bad_samples_counted_across_workers(tiny_synth, tmp_path):
    good, bad = _corrupt_copy(tiny_synth, tmp_path / "shards")
    cfg = _cfg(tmp_path, train_shards=str(tmp_path / "shards" / "*.h5"), val_shards=str(tiny_synth / "val"),
               num_workers=2, max_bad_fraction=0.5)
    dm = PosePairDataModule(cfg.data, seed=0)
    dm.setup("fit")
    for _ in dm.train_dataloader():
        pass
    assert dm.bad_samples > 0 and set(dm.bad_shards) == {"bad.h5"}


def test_extra_train_shards_pool_into_the_training_set_only_and_each_glob_must_match(tiny_synth, tmp_path):
    """data.extra_train_shards (the synth_mix lever) adds its shards to the training set; validation and test do
    not read them; a shard named twice counts once; a glob that matches nothing (a part not built) stops the run,
    naming the glob, instead of training silently on the rest."""
    base = PosePairDataModule(_cfg(tiny_synth).data, seed=0)
    base.setup(None)
    pooled = PosePairDataModule(_cfg(tiny_synth, extra_train_shards=[str(tiny_synth / "val" / "*.h5")]).data, seed=0)
    pooled.setup(None)
    assert len(base.train_set) == len(base.val_set) == 8
    assert len(pooled.train_set) == 16
    assert pooled.train_set.shard_paths == base.train_set.shard_paths + base.val_set.shard_paths
    assert pooled.val_set.shard_paths == base.val_set.shard_paths
    assert pooled.test_set.shard_paths == base.test_set.shard_paths
    assert pooled.summary()["train"] == {"pairs": 16, "shards": [str(p) for p in pooled.train_set.shard_paths]}
    twice = PosePairDataModule(_cfg(tiny_synth, extra_train_shards=[str(tiny_synth / "train")]).data, seed=0)
    twice.setup("fit")
    assert twice.train_set.shard_paths == base.train_set.shard_paths
    missing = str(tmp_path / "synth_rotzoom" / "train" / "*.h5")
    with pytest.raises(ValueError, match=r"no shards match .*synth_rotzoom/train/\*\.h5 \(one of"):
        PosePairDataModule(_cfg(tiny_synth, extra_train_shards=[missing]).data, seed=0).setup("fit")


def test_no_preloading(tiny_synth, tmp_path, monkeypatch):
    """Building a dataset over many shards reads no image, depth or keypoints; a sample reads just its pair."""
    for k in range(12):
        shutil.copy(next((tiny_synth / "train").glob("*.h5")), tmp_path / f"s{k:02d}.h5")
    calls = {"image": 0, "depth": 0}
    orig_image, orig_depth = ShardReader.image, ShardReader.depth

    def image(self, j):
        calls["image"] += 1
        return orig_image(self, j)

    def depth(self, j):
        calls["depth"] += 1
        return orig_depth(self, j)

    monkeypatch.setattr(ShardReader, "image", image)
    monkeypatch.setattr(ShardReader, "depth", depth)
    ds = PosePairDataset(tmp_path / "*.h5", image_size=(96, 128), num_queries=16)
    assert len(ds) == 12 * 8 and calls == {"image": 0, "depth": 0}
    assert all(r._h5 is None for r in ds.readers)  # no handle survives construction (none crosses a fork)
    ds[50]
    assert calls == {"image": 2, "depth": 2}
    assert sum(r._h5 is not None for r in ds.readers) == 1


def test_query_pruning_exact_vs_reference_by_hand():
    """K = [[100, 0, 50], [0, 100, 50], [0, 0, 1]], 101x101 images, camera 1 shifted by t = (1, 0, 0).

    Epipolar lines are the rows y = y0. (50, 50): kept by both. (-60, 50): its row crosses image 1 (exact keeps it),
    but lifted to depth d it lands at x = -60 + 100 / d: -35 (d = 4) and -59.75 (d = 400), both left of the image,
    so the reference's depth-range test drops it. (50, 300): the row y = 300 misses image 1 and is more than the
    diagonal (142.8 px) from every corner: dropped by both.
    """
    from capslight.data.dataset import reference_query_mask

    K = np.array([[100.0, 0, 50], [0, 100.0, 50], [0, 0, 1]])
    T = np.eye(4)
    T[0, 3] = 1.0
    F = fundamental_from_pose(torch.from_numpy(K)[None], torch.from_numpy(K)[None], torch.from_numpy(T)[None])[0]
    xy = np.array([[50.0, 50.0], [-60.0, 50.0], [50.0, 300.0]])
    exact = lines_cross_image(epipolar_lines(F[None], torch.from_numpy(xy)[None])[0], (101, 101))
    assert exact.tolist() == [True, True, False]
    assert reference_query_mask(xy, F.numpy(), (101, 101), K, K, T).tolist() == [True, False, False]
    # The corner/diagonal test alone: the line x = -10 misses the image (exact drops it) but lies within the
    # diagonal of all four corners (distances 10 and 110), so the reference keeps (50, 50); x = -200 is 200 px away.
    F_near = np.array([[0.0, 0, 1], [0, 0, 0], [0, 0, 10]])  # F x = (1, 0, 10) for every x with w = 1
    F_far = np.array([[0.0, 0, 1], [0, 0, 0], [0, 0, 200]])
    assert not lines_cross_image(torch.tensor([[1.0, 0.0, 10.0]]), (101, 101)).item()
    assert reference_query_mask(xy[:1], F_near, (101, 101), K, K, T).tolist() == [True]
    assert reference_query_mask(xy[:1], F_far, (101, 101), K, K, T).tolist() == [False]


def test_sample_queries_reference_pruning_masks_what_the_reference_drops():
    from capslight.data.dataset import reference_query_mask

    rng = np.random.default_rng(0)
    K = np.array([[50.0, 0, 31.5], [0, 50.0, 23.5], [0, 0, 1]])
    T = np.eye(4)
    T[:3, 3] = [1.5, 0.3, 0.2]
    F = fundamental_from_pose(torch.from_numpy(K)[None], torch.from_numpy(K)[None], torch.from_numpy(T)[None])[0]
    kp = rng.uniform([0, 0], [63, 47], (300, 2)).astype(np.float32)
    q, m = sample_queries(rng, kp, F, (48, 64), 100, 0.9, "reference", (K, K, T))
    ref = reference_query_mask(q, F.numpy(), (48, 64), K, K, T)
    assert m.any() and (ref[m]).all() and not ref[~m].any()
    with pytest.raises(ValueError, match="needs cameras"):
        sample_queries(rng, kp, F, (48, 64), 10, 0.9, "reference")
    with pytest.raises(ValueError, match="query_pruning='loose'"):
        PosePairDataset("nowhere", query_pruning="loose")


def test_config_rejects_unknown_query_pruning():
    from capslight.config import validate

    def errors(value):
        cfg = OmegaConf.structured(TrainConfig)
        cfg.data.query_pruning = value
        try:
            validate(cfg)
        except ValueError as e:
            return str(e)
        return ""

    assert "query_pruning" not in errors("reference")
    assert "data.query_pruning='loose' must be exact|reference" in errors("loose")


def test_a_key_with_a_size_loads_the_pair_at_that_size(tiny_synth):
    """(epoch, i, H, W) keys (progressive resizing): the same pair and the same per-sample randomness, with the
    camera, the queries and their ground truth in the pixels of the smaller image."""
    ds = PosePairDataset(tiny_synth / "train", image_size=(96, 128), num_queries=32, augment=False, seed=1)
    n = len(ds)
    big, same, small = ds[n + 3], ds[(1, 3)], ds[(1, 3, 48, 64)]
    for k in ("image0", "query0", "K0", "F"):
        torch.testing.assert_close(big[k], same[k])
    assert big["image0"].shape == (3, 96, 128) and small["image0"].shape == (3, 48, 64)
    assert big["pair_id"] == small["pair_id"]
    # the intrinsics of a half-size resize of the same view: focal lengths and the principal point halve
    # (about the pixel centres: c' = (c + 0.5) / 2 - 0.5)
    K, Ks = big["K0"], small["K0"]
    torch.testing.assert_close(Ks[:2, :2], K[:2, :2] / 2)
    torch.testing.assert_close(Ks[:2, 2], (K[:2, 2] + 0.5) / 2 - 0.5)
    q = small["query0"][small["query_mask"]]
    assert len(q) and bool((q >= 0).all()) and bool((q[:, 0] <= 63).all()) and bool((q[:, 1] <= 47).all())
    for bad, err in (((1, 3, 0, 64), ValueError), ((1,), TypeError), ((1, 3, 48), TypeError)):
        with pytest.raises(err, match="key"):
            ds[bad]
