"""Converter round trips: a COLMAP model written with pycolmap, a MegaDepth-layout folder, a pairs file, Strecha."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from capslight.data.converters import convert_colmap, convert_megadepth, convert_pairs_file
from capslight.data.pairs_file import PairRecord, read_pairs_file, write_pairs_file
from capslight.data.shards import ShardReader, rotation_angle_deg


def _look_at(C, target):
    f = target - C
    f /= np.linalg.norm(f)
    r = np.cross(f, [0, 1.0, 0])
    r /= np.linalg.norm(r)
    d = np.cross(f, r)
    R = np.stack([r, d, f], 0)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, -R @ C
    return T


def _cameras(n, rng, spread_deg=25.0):
    out = []
    for i in range(n):
        az = np.radians(-spread_deg + 2 * spread_deg * i / max(1, n - 1))
        C = 6 * np.array([np.sin(az), 0.2, np.cos(az)])
        out.append(_look_at(C, rng.normal(0, 0.1, 3)))
    return out


def _write_images(folder, names, rng, hw=(60, 80)):
    folder.mkdir(parents=True, exist_ok=True)
    for n in names:
        img = cv2.GaussianBlur(rng.integers(0, 256, (*hw, 3), dtype=np.uint8), (0, 0), 1.5)
        cv2.imwrite(str(folder / n), img)


def _rel(T0, T1):
    return T1 @ np.linalg.inv(T0)


def test_colmap_round_trip(tmp_path):
    import pycolmap

    rng = np.random.default_rng(0)
    w, h, f = 80, 60, 70.0
    Ts = _cameras(4, rng)
    rec = pycolmap.Reconstruction()
    cam = pycolmap.Camera.create_from_model_name(1, "PINHOLE", f, w, h)
    cam.params = [f, f * 1.01, 40.0, 30.0]
    rec.add_camera_with_trivial_rig(cam)
    X = rng.uniform(-1, 1, (60, 3))
    names = [f"im{i}.jpg" for i in range(4)]
    # Image i sees points [15 i, 15 i + 30): neighbours share 15, others none.
    vis = {i: range(15 * i, min(60, 15 * i + 30)) for i in range(4)}
    for i, T in enumerate(Ts):
        x = (cam.calibration_matrix() @ (T[:3, :3] @ X.T + T[:3, 3:4])).T
        kp = x[:, :2] / x[:, 2:]
        im = pycolmap.Image(name=names[i], keypoints=kp, camera_id=1, image_id=i + 1)
        rec.add_image_with_trivial_frame(im, pycolmap.Rigid3d(T[:3, :]))
    for p in range(60):
        track = pycolmap.Track([pycolmap.TrackElement(i + 1, p) for i in range(4) if p in vis[i]])
        rec.add_point3D(X[p], track)
    model = tmp_path / "sparse"
    model.mkdir()
    rec.write(str(model))
    _write_images(tmp_path / "images", names, rng)

    stats = convert_colmap(model, tmp_path / "images", tmp_path / "out", scene="toy", min_shared=10, progress=False)
    assert stats["pairs"] == 3  # (0,1), (1,2), (2,3) share 15 points each
    r = ShardReader(stats["shards"][0])
    assert len(r) == 3 and r.scenes == ["toy"]
    K_expect = np.array([[f, 0, 39.5], [0, f * 1.01, 29.5], [0, 0, 1]])  # COLMAP centre at 0.5 -> capslight 0
    for i in range(len(r)):
        p = r.pair(i)
        c0, c1 = r.camera(p["image0"]), r.camera(p["image1"])
        i0, i1 = names.index(c0["name"]), names.index(c1["name"])
        assert abs(i0 - i1) == 1
        np.testing.assert_allclose(c0["K"], K_expect, atol=1e-9)
        np.testing.assert_allclose(c0["T_w2c"], Ts[i0], atol=1e-9)
        np.testing.assert_allclose(c1["T_w2c"], Ts[i1], atol=1e-9)
        assert p["overlap"] == pytest.approx(15 / min(len(vis[i0]), len(vis[i1])))
        assert r.encoded(p["image0"]) == (tmp_path / "images" / c0["name"]).read_bytes()  # bytes as stored
        assert r.keypoints(p["image0"]) is not None
    # Rerunning skips the finished shard.
    mtime = stats["shards"][0].stat().st_mtime_ns
    convert_colmap(model, tmp_path / "images", tmp_path / "out", scene="toy", min_shared=10, progress=False)
    assert stats["shards"][0].stat().st_mtime_ns == mtime


def _write_megadepth(root, rng, Ts, names, K, rot_bad=False):
    aligned = root / "0001" / "dense0" / "aligned"
    _write_images(aligned / "images", names, rng, hw=(120, 160))
    lines = []
    for n, T in zip(names, Ts):
        nums = [K[0, 0], K[1, 1], K[0, 2], K[1, 2], *T[:3, :3].ravel(), *T[:3, 3]]
        vals = [n, "160", "120", *(repr(float(v)) for v in nums)]
        lines.append(" ".join(vals))
    (aligned / "img_cam.txt").write_text("\n".join(lines) + "\n")
    pairs = [f"{names[0]} {names[1]} 0.5 extra", f"{names[1]} {names[2]}", f"{names[0]} {names[2]} 0.3"]
    (aligned / "pairs.txt").write_text("\n".join(pairs) + "\n")
    return aligned


def test_megadepth_round_trip_with_resize_and_rotation_filter(tmp_path):
    rng = np.random.default_rng(1)
    names = ["a.jpg", "b.jpg", "c.jpg"]
    Ts = _cameras(2, rng, 20)
    # c is rotated 90 degrees about its optical axis from b: the pair (b, c) and (a, c) exceed 80 degrees.
    Rz = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    Tc = Ts[1].copy()
    Tc[:3, :3] = Rz @ Ts[1][:3, :3]
    Tc[:3, 3] = Rz @ Ts[1][:3, 3]
    Ts = [*Ts, Tc]
    K = np.array([[150.0, 0, 80.0], [0, 150.0, 60.0], [0, 0, 1]])
    _write_megadepth(tmp_path / "md", rng, Ts, names, K)
    stats = convert_megadepth(tmp_path / "md", tmp_path / "out", max_size=80, progress=False)
    assert stats["pairs"] == 1 and stats["dropped_rotation"] == 2
    r = ShardReader(stats["shards"][0])
    p = r.pair(0)
    c0, c1 = r.camera(p["image0"]), r.camera(p["image1"])
    assert (c0["name"], c1["name"]) == ("a.jpg", "b.jpg") and p["overlap"] == 0.5
    assert r.image(p["image0"]).shape == (60, 80, 3) and (c0["width"], c0["height"]) == (80, 60)
    s = 0.5  # f' = f s, c' = (c + 0.5) s - 0.5 after the COLMAP corner-to-centre shift c - 0.5
    np.testing.assert_allclose(c0["K"], [[150 * s, 0, (80 - 0.5 + 0.5) * s - 0.5],
                                         [0, 150 * s, (60 - 0.5 + 0.5) * s - 0.5], [0, 0, 1]], atol=1e-9)
    np.testing.assert_allclose(_rel(c0["T_w2c"], c1["T_w2c"]), _rel(Ts[0], Ts[1]), atol=1e-12)
    assert p["rotation_deg"] == pytest.approx(rotation_angle_deg(_rel(Ts[0], Ts[1])[:3, :3]))
    # No filter: all three pairs but (b, c): c turns about b's centre, a pair without baseline that check refuses.
    s2 = convert_megadepth(tmp_path / "md", tmp_path / "out2", max_rotation_deg=None, num_keypoints=0,
                           progress=False)
    assert s2["pairs"] == 2 and len(ShardReader(s2["shards"][0])) == 2
    assert s2["dropped_degenerate"] == ["b.jpg - c.jpg: degenerate baseline (no translation between the views)"]
    assert ShardReader(s2["shards"][0]).keypoints(0) is None


def test_megadepth_bad_img_cam_names_file_and_line(tmp_path):
    rng = np.random.default_rng(2)
    aligned = _write_megadepth(tmp_path / "md", rng, _cameras(3, rng), ["a.jpg", "b.jpg", "c.jpg"],
                               np.diag([100.0, 100.0, 1.0]))
    lines = (aligned / "img_cam.txt").read_text().splitlines()
    lines[1] = lines[1].rsplit(" ", 1)[0]
    (aligned / "img_cam.txt").write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=r"img_cam.txt:2: expected 19 fields"):
        convert_megadepth(tmp_path / "md", tmp_path / "out", progress=False)


def _three_views(img_dir, rng):
    """Three images in ``img_dir`` of three cameras (world-to-camera ``Ts``) with one K, and the pair records of all
    three pairs."""
    Ts = _cameras(3, rng)
    names = ["x.png", "y.png", "z.png"]
    _write_images(img_dir, names, rng)
    K = np.array([[70.0, 0, 39.5], [0, 70.0, 29.5], [0, 0, 1]])
    recs = [PairRecord(names[i], names[j], 0, 0, K, K, _rel(Ts[i], Ts[j])) for i, j in ((0, 1), (0, 2), (1, 2))]
    return names, K, Ts, recs


def test_pairs_file_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    names, K, Ts, recs = _three_views(tmp_path / "img", rng)
    write_pairs_file(tmp_path / "pairs.txt", recs)
    stats = convert_pairs_file(tmp_path / "pairs.txt", tmp_path / "img", tmp_path / "out", scene="toy",
                               progress=False)
    assert stats == {**stats, "pairs": 3, "images": 3, "inconsistent": 0}
    _check_against_pairs(stats["shards"], read_pairs_file(tmp_path / "pairs.txt"), tmp_path / "img")
    # An inconsistent file (the third pair's pose disagrees with the chain): image 1 is duplicated for it.
    recs[2] = PairRecord(names[1], names[2], 0, 0, K, K, _rel(Ts[1], _cameras(3, rng, 40)[2]))
    write_pairs_file(tmp_path / "bad.txt", recs)
    s2 = convert_pairs_file(tmp_path / "bad.txt", tmp_path / "img", tmp_path / "out2", scene="toy", progress=False)
    assert s2["inconsistent"] >= 1 and s2["images"] == 3 + s2["inconsistent"]
    _check_against_pairs(s2["shards"], recs, tmp_path / "img")


def _check_against_pairs(shards, recs, img_dir, atol=1e-9):
    got = []
    for s in shards:
        r = ShardReader(s)
        for i in range(len(r)):
            p = r.pair(i)
            got.append((r.camera(p["image0"]), r.camera(p["image1"]), r, p))
    assert len(got) == len(recs)
    for (c0, c1, r, p), rec in zip(got, recs):
        assert (c0["name"], c1["name"]) == (rec.name0, rec.name1)
        np.testing.assert_allclose(c0["K"], rec.K0, atol=atol)
        np.testing.assert_allclose(c1["K"], rec.K1, atol=atol)
        np.testing.assert_allclose(_rel(c0["T_w2c"], c1["T_w2c"]), rec.T_0to1, atol=1e-6)
        assert r.encoded(p["image0"]) == (img_dir / rec.name0).read_bytes()


@pytest.mark.shared_data
@pytest.mark.parametrize("scene", ["strecha_herz_jesus_p8", "strecha_fountain_p11"])
def test_strecha_pairs_and_colmap(shared_data, tmp_path, scene):
    root = shared_data / "pose" / scene
    if not root.is_dir():
        pytest.skip(f"{root} not found")
    recs = read_pairs_file(root / "pairs_with_gt.txt")
    stats = convert_pairs_file(root / "pairs_with_gt.txt", root / "images", tmp_path / "pairs", num_keypoints=64,
                               progress=False)
    assert stats["inconsistent"] == 0 and stats["pairs"] == len(recs)
    _check_against_pairs(stats["shards"], recs, root / "images")
    # Not compared with colmap_gt/: its images.txt stores the quaternion of the transposed rotation (checked:
    # [R(q)^T | t] reproduces pairs_with_gt.txt to 1e-5, [R(q) | t] does not), so it is no ground truth for this.


def test_a_rerun_never_deletes_a_shard_of_another_source(tmp_path):
    *_, recs = _three_views(tmp_path / "img", np.random.default_rng(4))
    write_pairs_file(tmp_path / "a.txt", recs)
    write_pairs_file(tmp_path / "b.txt", recs[:2])
    kw = dict(scene="toy", progress=False)
    (shard,) = convert_pairs_file(tmp_path / "a.txt", tmp_path / "img", tmp_path / "out", **kw)["shards"]
    (other,) = convert_pairs_file(tmp_path / "b.txt", tmp_path / "img", tmp_path / "out_b", **kw)["shards"]
    # another source's shard where a longer run of a.txt would have written its second shard
    foreign = shard.parent / shard.name.replace("_000", "_001")
    foreign.write_bytes(other.read_bytes())
    with pytest.raises(ValueError, match=str(foreign.name)):
        convert_pairs_file(tmp_path / "a.txt", tmp_path / "img", tmp_path / "out", **kw)
    assert foreign.read_bytes() == other.read_bytes()
