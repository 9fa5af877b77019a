"""Shards, pairs files and transforms: real HDF5 files, real JPEG/PNG codecs."""

from __future__ import annotations

import pickle

import cv2
import h5py
import numpy as np
import pytest
import torch

from capslight.data.pairs_file import PairRecord, read_pairs_file, write_pairs_file
from capslight.data.shards import FORMAT_VERSION, ShardError, ShardReader, ShardWriter, rotation_angle_deg
from capslight.data.transforms import IMAGENET_MEAN, IMAGENET_STD, normalize, resize_crop, transform_points


def _rot(axis: np.ndarray, deg: float) -> np.ndarray:
    R, _ = cv2.Rodrigues(np.asarray(axis, np.float64).reshape(3) / np.linalg.norm(axis) * np.radians(deg))
    return R


def _pose(R: np.ndarray, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def _write_small_shard(path, rng):
    imgs = [rng.integers(0, 256, (24, 32, 3), dtype=np.uint8) for _ in range(3)]
    imgs[1] = cv2.GaussianBlur(imgs[1], (0, 0), 3)  # smooth, so JPEG is close
    K = np.array([[30.0, 0, 15.5], [0, 30.0, 11.5], [0, 0, 1]])
    Ts = [np.eye(4), _pose(_rot([0, 1, 0], 20), [1, 0, 0]), _pose(_rot([1, 0, 0], 35), [0, 1, 0])]
    depth = rng.uniform(1, 5, (24, 32)).astype(np.float32)
    kps = rng.uniform(0, 20, (7, 2)).astype(np.float32)
    png = cv2.imencode(".png", cv2.cvtColor(imgs[2], cv2.COLOR_RGB2BGR))[1].tobytes()
    with ShardWriter(path) as w:
        a = w.add_image(imgs[0], K, Ts[0], name="a.png", scene="s0", depth=depth, keypoints=kps, fmt="png")
        b = w.add_image(imgs[1], K, Ts[1], name="b.jpg", scene="s0")
        c = w.add_image(png, K, Ts[2], name="c.png", scene="s1")
        w.add_pair(a, b, overlap=0.5)
        w.add_pair(a, c)
        w.add_pair(b, c, rotation_deg=12.0)
    return imgs, K, Ts, depth, kps


def test_a_shard_fingerprint_is_its_builds_or_a_hash_of_its_content(tmp_path):
    """A shard without a build fingerprint is identified by its pairs, cameras and names: the same content gives
    the same fingerprint wherever it lies; one moved pose or a shard of a build gives another."""
    import shutil

    _write_small_shard(tmp_path / "a.h5", np.random.default_rng(0))
    fp = ShardReader(tmp_path / "a.h5").fingerprint()
    assert fp.startswith("sha256:")
    (tmp_path / "moved").mkdir()
    shutil.copy(tmp_path / "a.h5", tmp_path / "moved" / "b.h5")
    assert ShardReader(tmp_path / "moved" / "b.h5").fingerprint() == fp
    with h5py.File(tmp_path / "moved" / "b.h5", "a") as f:
        T = f["images/T_w2c"][()]
        T[1, 0, 3] += 1e-3
        f["images/T_w2c"][...] = T
    assert ShardReader(tmp_path / "moved" / "b.h5").fingerprint() not in (fp, None)
    with h5py.File(tmp_path / "a.h5", "a") as f:
        f.attrs["fingerprint"] = "abc123"
    assert ShardReader(tmp_path / "a.h5").fingerprint() == "abc123"


def test_shard_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    path = tmp_path / "s.h5"
    imgs, K, Ts, depth, kps = _write_small_shard(path, rng)
    assert path.is_file() and not (tmp_path / "s.h5.tmp").exists()
    r = ShardReader(path)
    assert len(r) == 3 and r.num_images == 3 and r.scenes == ["s0", "s1"]
    p0 = r.pair(0)
    assert p0 == {"image0": 0, "image1": 1, "scene": "s0", "rotation_deg": pytest.approx(20.0),
                  "overlap": 0.5}
    assert r.pair(1)["rotation_deg"] == pytest.approx(rotation_angle_deg(Ts[2][:3, :3]))
    assert r.pair(1)["overlap"] == -1.0
    assert r.pair(2)["rotation_deg"] == 12.0
    np.testing.assert_array_equal(r.image(0), imgs[0])  # PNG is lossless
    np.testing.assert_array_equal(r.image(2), imgs[2])
    assert np.abs(r.image(1).astype(int) - imgs[1]).mean() < 8  # JPEG: lossy but close
    cam = r.camera(2)
    assert cam["name"] == "c.png" and cam["scene"] == "s1" and (cam["width"], cam["height"]) == (32, 24)
    np.testing.assert_array_equal(cam["K"], K)
    np.testing.assert_array_equal(cam["T_w2c"], Ts[2])
    np.testing.assert_allclose(r.depth(0), depth, rtol=1e-3)  # float16 storage
    assert r.depth(1) is None and r.keypoints(1) is None
    np.testing.assert_array_equal(r.keypoints(0), kps)
    with pytest.raises(IndexError):
        r.image(3)
    with h5py.File(path) as f:
        assert f.attrs["format_version"] == FORMAT_VERSION
        # no pickles: every dataset is numeric, bool or an h5py string
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                assert obj.dtype.kind in "iufb" or h5py.check_string_dtype(obj.dtype) is not None, name
        f.visititems(visit)


def test_reader_pickles_without_handle(tmp_path):
    path = tmp_path / "s.h5"
    _write_small_shard(path, np.random.default_rng(1))
    r = ShardReader(path)
    img = r.image(0)
    r2 = pickle.loads(pickle.dumps(r))
    assert r2._h5 is None
    np.testing.assert_array_equal(r2.image(0), img)


def test_writer_exception_leaves_nothing(tmp_path):
    path = tmp_path / "s.h5"
    with pytest.raises(RuntimeError), ShardWriter(path) as w:
        w.add_image(np.zeros((8, 8, 3), np.uint8), np.eye(3), np.eye(4), name="x", scene="s")
        raise RuntimeError("interrupted")
    assert not path.exists() and not (tmp_path / "s.h5.tmp").exists()


def test_writer_rejects_bad_input(tmp_path):
    with ShardWriter(tmp_path / "s.h5") as w:
        with pytest.raises(ValueError, match="K must be"):
            w.add_image(np.zeros((8, 8, 3), np.uint8), np.full((3, 3), np.nan), np.eye(4), name="x",
                        scene="s")
        with pytest.raises(ValueError, match="not a decodable"):
            w.add_image(b"not an image", np.eye(3), np.eye(4), name="x", scene="s")
        with pytest.raises(ValueError, match="pair"):
            w.add_pair(0, 1)


def test_reader_rejects_wrong_version_and_garbage(tmp_path):
    path = tmp_path / "s.h5"
    _write_small_shard(path, np.random.default_rng(2))
    with h5py.File(path, "a") as f:
        f.attrs["format_version"] = 99
    with pytest.raises(ShardError, match="format_version"):
        ShardReader(path)
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"\x00" * 100)
    with pytest.raises(ShardError, match="junk.h5"):
        ShardReader(junk)


def test_pairs_file_round_trip_and_errors(tmp_path):
    rng = np.random.default_rng(3)
    recs = []
    for i in range(3):
        K0 = np.array([[500 + i, 0, 320.25], [0, 501, 240.5], [0, 0, 1]])
        T = _pose(_rot(rng.normal(size=3), 10 * i + 1), rng.normal(size=3))
        recs.append(PairRecord(f"a{i}.jpg", f"b{i}.jpg", 0, i % 4, K0, K0 * 1.1, T))
    path = tmp_path / "pairs.txt"
    write_pairs_file(path, recs)
    back = read_pairs_file(path)
    assert len(back) == 3
    for a, b in zip(recs, back):
        assert (a.name0, a.name1, a.rot0, a.rot1) == (b.name0, b.name1, b.rot0, b.rot1)
        for k in ("K0", "K1", "T_0to1"):
            np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
            assert getattr(b, k).dtype == np.float64
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0], "# comment", "", lines[1] + " 7"]) + "\n")
    with pytest.raises(ValueError, match=r"pairs.txt:4: expected 38 fields"):
        read_pairs_file(path)


def test_resize_crop_keeps_projection():
    """A 3D point projects to the transformed pixel under the transformed K."""
    rng = np.random.default_rng(4)
    img = rng.integers(0, 256, (300, 500, 3), dtype=np.uint8)
    K = np.array([[400.0, 0, 249.5], [0, 410.0, 149.5], [0, 0, 1]])
    out, K2, _, params = resize_crop(img, K, (96, 128))
    assert out.shape == (96, 128, 3)
    X = rng.uniform([-1, -1, 2], [1, 1, 4], (20, 3))
    x = (K @ X.T).T
    x = x[:, :2] / x[:, 2:]
    x2 = (K2 @ X.T).T
    x2 = x2[:, :2] / x2[:, 2:]
    np.testing.assert_allclose(transform_points(x, params), x2, atol=1e-4)


def test_normalize_matches_imagenet_stats():
    x = torch.tensor(IMAGENET_MEAN)[:, None, None].expand(3, 4, 4) + torch.tensor(IMAGENET_STD)[:, None, None]
    torch.testing.assert_close(normalize(x), torch.ones(3, 4, 4))


@pytest.mark.parametrize("deg", [1e-5, 0.01, 20.0, 90.0, 179.0, 180.0])
def test_rotation_angle_is_accurate_everywhere(deg):
    R = _rot([0.3, -1.0, 0.2], deg)
    assert rotation_angle_deg(R) == pytest.approx(deg, rel=1e-7, abs=1e-9)
