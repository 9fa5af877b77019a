"""Hostile or careless data input: each case asserts the named error or the refused reuse.

Real HDF5 files, real converters, a real (small) synth build; corruption is done the way it happens (bytes flipped
in the file, arrays rewritten with h5py, a build killed half-way).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest

from capslight.data.check import check_shard
from capslight.data.cli import main
from capslight.data.converters import convert_pairs_file, load_image_record
from capslight.data.dataset import BadDataError, PosePairDataset
from capslight.data.pairs_file import PairRecord, write_pairs_file
from capslight.data.shards import ShardError, ShardReader, ShardWriter, validate_intrinsics
from capslight.data.synth import build as synth_mod
from capslight.data.synth import build_synth_dataset

K_GOOD = np.array([[40.0, 0, 31.5], [0, 40.0, 23.5], [0, 0, 1]])


def _pose(tx: float) -> np.ndarray:
    T = np.eye(4)
    T[0, 3] = tx
    return T


def _shard(path, rng, K=K_GOOD, n_pairs=2):
    """Three 48x64 views with depth and keypoints, ``n_pairs`` pairs."""
    with ShardWriter(path) as w:
        idx = [w.add_image(cv2.GaussianBlur(rng.integers(0, 256, (48, 64, 3), dtype=np.uint8), (0, 0), 1.0), K,
                           _pose(0.3 * j), name=f"v{j}.png", scene="s", depth=np.full((48, 64), 3.0, np.float32),
                           keypoints=rng.uniform(5, 40, (20, 2)), fmt="png") for j in range(3)]
        for a, b in [(0, 1), (1, 2)][:n_pairs]:
            w.add_pair(idx[a], idx[b])
    return path


def _keys(problems):
    return {k for k, _ in problems}


# -- item 5: geometry and shapes ------------------------------------------------------------------------------------
def test_validate_intrinsics_cases():
    assert validate_intrinsics(K_GOOD, 64, 48) is None
    zero_f = K_GOOD.copy()
    zero_f[0, 0] = 0
    assert "focal length" in validate_intrinsics(zero_f, 64, 48)
    big = np.array([[800.0, 0, 511.5], [0, 800.0, 341.0], [0, 0, 1]])  # the K of a 1024x683 image
    assert validate_intrinsics(big, 1024, 683) is None
    assert "far outside the 8x8 image" in validate_intrinsics(big, 8, 8)
    scaled = K_GOOD * 2  # a homogeneous multiple is not an intrinsics matrix
    assert "not an intrinsics matrix" in validate_intrinsics(scaled, 64, 48)


def test_writer_refuses_bad_geometry_naming_the_image(tmp_path):
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (8, 8, 3), dtype=np.uint8)
    big = np.array([[800.0, 0, 511.5], [0, 800.0, 341.0], [0, 0, 1]])
    with ShardWriter(tmp_path / "a.h5") as w:
        with pytest.raises(ValueError, match=r"'tiny.png'.*far outside the 8x8 image"):
            w.add_image(img, big, np.eye(4), name="tiny.png", scene="s")
        K8 = np.array([[0.0, 0, 3.5], [0, 8.0, 3.5], [0, 0, 1]])
        with pytest.raises(ValueError, match=r"'z.png'.*focal length"):
            w.add_image(img, K8, np.eye(4), name="z.png", scene="s")
        K8[0, 0] = 8.0
        with pytest.raises(ValueError, match=r"keypoints must be finite \(M, 2\); got shape \(5, 3\)"):
            w.add_image(img, K8, np.eye(4), name="k.png", scene="s", keypoints=np.zeros((5, 3)))
        with pytest.raises(ValueError, match=r"depth shape \(4, 8\) != image shape \(8, 8\)"):
            w.add_image(img, K8, np.eye(4), name="d.png", scene="s", depth=np.ones((4, 8)))


def test_converter_refuses_stretched_depth_and_wrong_k(tmp_path):
    cv2.imwrite(str(tmp_path / "im.png"), np.zeros((48, 64, 3), np.uint8))
    with pytest.raises(ValueError, match=r"im.png: depth shape \(48, 48\) does not match"):
        load_image_record(tmp_path / "im.png", "im.png", "s", K_GOOD, np.eye(4), depth=np.ones((48, 48)))
    rec = load_image_record(tmp_path / "im.png", "im.png", "s", K_GOOD, np.eye(4), depth=np.ones((24, 32)))
    assert rec.depth.shape == (48, 64)  # same aspect, half resolution: resampled
    big = np.array([[800.0, 0, 511.5], [0, 800.0, 341.0], [0, 0, 1]])
    with pytest.raises(ValueError, match=r"im.png: principal point"):
        load_image_record(tmp_path / "im.png", "im.png", "s", big, np.eye(4))


def _rewrite(path, key, value):
    """Replace a dataset as a careless tool would: new values, valid checksums."""
    with h5py.File(path, "a") as f:
        del f[key]
        f.create_dataset(key, data=value)


def test_check_and_loader_name_bad_k_depth_keypoints_and_short_pairs(tmp_path):
    rng = np.random.default_rng(1)
    good = _shard(tmp_path / "good.h5", rng)
    assert check_shard(good) == []
    cases = {}
    for name, key, fn in [
        ("zero_f.h5", "images/K", lambda K: K * np.array([0, 1, 1])[None, :, None]),
        ("depth.h5", "depth/000001", lambda d: np.ones((48, 48), np.float16)),
        ("kp.h5", "keypoints/000000", lambda k: np.zeros((6, 3), np.float32)),
    ]:
        p = tmp_path / name
        shutil.copy(good, p)
        with h5py.File(p, "r") as f:
            val = f[key][()]
        _rewrite(p, key, fn(val))
        cases[name] = p
    assert "images/K[0]" in _keys(check_shard(cases["zero_f.h5"]))
    assert "depth/000001" in _keys(check_shard(cases["depth.h5"]))
    assert "keypoints/000000" in _keys(check_shard(cases["kp.h5"]))
    with pytest.raises(ShardError, match=r"depth/000001.*depth shape \(48, 48\) != image shape \(48, 64\)"):
        ShardReader(cases["depth.h5"]).depth(1)
    with pytest.raises(ShardError, match=r"keypoints/000000.*\(M, 2\); got shape \(6, 3\)"):
        ShardReader(cases["kp.h5"]).keypoints(0)
    # The loader names shard, key and pair, and chains the shard error as the cause.
    ds = PosePairDataset(cases["zero_f.h5"], image_size=(48, 64), num_queries=8, max_bad_fraction=0.0)
    with pytest.raises(BadDataError) as ei:
        ds[0]
    e = ei.value
    assert e.key == "images/K[0]" and e.pair == "zero_f.h5:0" and isinstance(e.__cause__, ShardError)
    assert "zero_f.h5" in str(e) and "focal length" in str(e)
    # pairs/image1 shorter than pairs/image0: refused on open, naming the key (not an IndexError in training).
    short = tmp_path / "short.h5"
    shutil.copy(good, short)
    _rewrite(short, "pairs/image1", np.array([1], np.int32))
    with pytest.raises(ShardError, match=r"\[pairs/image1\] shape \(1,\) does not match pairs/image0"):
        PosePairDataset(short, image_size=(48, 64), num_queries=8)
    assert _keys(check_shard(short)) == {"pairs/image1"}


def _break(case, path):
    """Rewrite one dataset of a good shard as a careless tool would; returns the key ``check`` must name."""
    key, bad = {"non_rigid": ("images/T_w2c", "images/T_w2c[1]"), "self_pair": ("pairs/image1", "pairs[0]"),
                "no_baseline": ("images/T_w2c", "pairs[0]"), "nan_keypoints": ("keypoints/000000", "keypoints/000000"),
                }.get(case, ("depth/000000", "depth/000000"))
    with h5py.File(path, "r") as f:
        val = f[key][()]
    if case == "non_rigid":  # image 1's rotation scaled by 1.1
        val[1, :3, :3] *= 1.1
    elif case == "self_pair":  # pair 0 = (0, 0)
        val = np.array([0, 2], np.int32)
    elif case == "no_baseline":  # image 1 where image 0 is (a photo and its copy)
        val[1] = val[0]
    elif case == "nan_keypoints":
        val[3] = np.nan
    else:  # the depth of image 0 all inf, negative or zero
        val = np.full(val.shape, {"inf_depth": np.inf, "negative_depth": -2.0, "zero_depth": 0.0}[case], np.float16)
    _rewrite(path, key, val)
    return bad


@pytest.mark.parametrize("case", ["non_rigid", "self_pair", "no_baseline", "nan_keypoints", "inf_depth",
                                  "negative_depth", "zero_depth"])
def test_loader_refuses_what_check_refuses(tmp_path, case):
    p = _shard(tmp_path / "s.h5", np.random.default_rng(6))
    assert check_shard(p) == []
    bad = _break(case, p)
    assert bad in _keys(check_shard(p))
    ds = PosePairDataset(p, image_size=(48, 64), num_queries=8, max_bad_fraction=0.0)
    with pytest.raises(BadDataError) as ei:
        ds[0]
    assert ei.value.key == bad and ei.value.pair == "s.h5:0" and isinstance(ei.value.__cause__, ShardError)


@pytest.mark.parametrize("case", ["inf_depth", "negative_depth", "zero_depth"])
def test_shards_benchmark_skips_pairs_whose_depth_has_no_valid_value(tmp_path, case):
    from capslight.benchmarks.shard_pairs import evaluate_shards, format_markdown
    from capslight.features.classical import SiftMethod

    p = _shard(tmp_path / "s.h5", np.random.default_rng(7))  # pairs (0, 1), (1, 2)
    _break(case, p)  # image 0's depth: pair 0 has no ground truth at all
    res = evaluate_shards([p], {"sift": SiftMethod()}, num_keypoints=64, progress=False)
    assert res["num_pairs"] == 1 and res["skipped_invalid_depth"] == 1
    assert res["skipped_pairs"] == ["s.h5:0: depth/000000: depth has no positive finite value (all zero, negative, "
                                    "inf or NaN)"]
    assert "Skipped 1 pair(s) whose depth has no positive finite value: s.h5:0." in format_markdown(res)


def test_writer_refuses_a_pair_without_baseline(tmp_path):
    img = np.zeros((16, 16, 3), np.uint8)
    with ShardWriter(tmp_path / "s.h5") as w:
        a = w.add_image(img, np.diag([10.0, 10.0, 1.0]), np.eye(4), name="a.png", scene="s")
        b = w.add_image(img, np.diag([10.0, 10.0, 1.0]), np.eye(4), name="a copy.png", scene="s")
        with pytest.raises(ValueError, match=r"pair \('a.png', 'a copy.png'\): degenerate baseline"):
            w.add_pair(a, b)


def test_check_refuses_a_zero_pair_shard(tmp_path):
    p = _shard(tmp_path / "empty.h5", np.random.default_rng(2), n_pairs=0)
    assert _keys(check_shard(p)) == {"pairs/image0"}


def _flip_byte(path, key, at=0):
    with h5py.File(path, "r") as f:
        d = f[key]
        off = d.id.get_chunk_info(0).byte_offset if d.chunks else d.id.get_offset()
    with open(path, "r+b") as fh:
        fh.seek(off + at)
        b = fh.read(1)
        fh.seek(off + at)
        fh.write(bytes([b[0] ^ 0x10]))


@pytest.mark.parametrize("key", ["images/K", "images/T_w2c", "encoded/000001"])
def test_flipped_byte_is_caught_by_check_and_loader(tmp_path, key):
    p = _shard(tmp_path / "s.h5", np.random.default_rng(3))
    _flip_byte(p, key, at=17)
    probs = check_shard(p)
    assert probs and any("checksum" in msg for _, msg in probs), probs
    with pytest.raises((BadDataError, ShardError)):
        ds = PosePairDataset(p, image_size=(48, 64), num_queries=8, max_bad_fraction=0.0)
        ds[0]


def test_format_1_shards_are_still_read(tmp_path):
    p = _shard(tmp_path / "v1.h5", np.random.default_rng(4))
    with h5py.File(p, "a") as f:
        f.attrs["format_version"] = 1
    r = ShardReader(p)
    assert r.format_version == 1 and len(r) == 2 and check_shard(p) == []


# -- item 3: converters key shards by their input -------------------------------------------------------------------
def _pairs_setup(tmp_path, n=3):
    rng = np.random.default_rng(5)
    img = tmp_path / "img"
    img.mkdir(exist_ok=True)
    names = [f"i{j}.png" for j in range(n + 1)]
    for nm in names:
        cv2.imwrite(str(img / nm), cv2.GaussianBlur(rng.integers(0, 256, (48, 64, 3), dtype=np.uint8), (0, 0), 1))
    recs = [PairRecord(names[j], names[j + 1], 0, 0, K_GOOD, K_GOOD, _pose(-0.2)) for j in range(n)]
    return img, names, recs


def test_pairs_rerun_skips_same_input_and_rebuilds_changed_input(tmp_path):
    img, names, recs = _pairs_setup(tmp_path)
    write_pairs_file(tmp_path / "pairs.txt", recs)
    kw = dict(num_keypoints=16, progress=False)
    s1 = convert_pairs_file(tmp_path / "pairs.txt", img, tmp_path / "out", **kw)
    (shard,) = s1["shards"]
    mtime = shard.stat().st_mtime_ns
    convert_pairs_file(tmp_path / "pairs.txt", img, tmp_path / "out", **kw)
    assert shard.stat().st_mtime_ns == mtime  # identical input: kept
    K2 = K_GOOD.copy()
    K2[0, 0] = 45.0
    write_pairs_file(tmp_path / "pairs.txt", [PairRecord(r.name0, r.name1, 0, 0, K2, K2, r.T_0to1) for r in recs])
    convert_pairs_file(tmp_path / "pairs.txt", img, tmp_path / "out", **kw)
    assert ShardReader(shard).camera(0)["K"][0, 0] == 45.0  # another pairs file content: rebuilt
    convert_pairs_file(tmp_path / "pairs.txt", img, tmp_path / "out", max_size=32, **kw)
    assert ShardReader(shard).camera(0)["width"] == 32  # another max_size: rebuilt
    cv2.imwrite(str(img / names[0]), np.full((48, 64, 3), 77, np.uint8))
    convert_pairs_file(tmp_path / "pairs.txt", img, tmp_path / "out", max_size=32, **kw)
    assert cv2.imdecode(np.frombuffer(ShardReader(shard).encoded(0), np.uint8), cv2.IMREAD_COLOR).std() < 2


def test_pairs_relative_path_two_files_and_fewer_pairs(tmp_path, monkeypatch):
    img, _, recs = _pairs_setup(tmp_path)
    ev = tmp_path / "evalset"
    ev.mkdir()
    write_pairs_file(ev / "a.txt", recs)
    write_pairs_file(ev / "b.txt", recs[:1])
    monkeypatch.chdir(ev)
    sa = convert_pairs_file("a.txt", img, tmp_path / "out", num_keypoints=0, pairs_per_shard=1, progress=False)
    sb = convert_pairs_file("b.txt", img, tmp_path / "out", num_keypoints=0, pairs_per_shard=1, progress=False)
    names_a = [p.name for p in sa["shards"]]
    assert names_a == ["evalset_a_000.h5", "evalset_a_001.h5", "evalset_a_002.h5"]
    assert [p.name for p in sb["shards"]] == ["evalset_b_000.h5"]
    assert ShardReader(sa["shards"][0]).scenes == ["evalset"]
    # a.txt shrinks to one pair: its shards 001, 002 go, b's shard stays, a foreign file stays.
    (tmp_path / "out" / "evalset_a_007.h5").write_bytes(b"not ours")
    write_pairs_file(ev / "a.txt", recs[:1])
    convert_pairs_file("a.txt", img, tmp_path / "out", num_keypoints=0, pairs_per_shard=1, progress=False)
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["evalset_a_000.h5", "evalset_a_007.h5",
                                                                  "evalset_b_000.h5"]
    # Another pairs file of the same name elsewhere, same scene: refused, naming both sources.
    other = tmp_path / "other"
    other.mkdir()
    write_pairs_file(other / "a.txt", recs[1:2])
    with pytest.raises(ValueError, match=r"was made from .*evalset/a.txt, not from .*other/a.txt"):
        convert_pairs_file(other / "a.txt", img, tmp_path / "out", scene="evalset", num_keypoints=0,
                           pairs_per_shard=1, progress=False)


# -- items 3 and 10: synth ------------------------------------------------------------------------------------------
def _synth(out, n, **kw):
    return build_synth_dataset(out, seed=0, splits={"train": n}, pairs_per_shard=4, num_keypoints=32,
                               progress=False, image_size=(48, 64), **kw)


def test_synth_rebuild_with_fewer_pairs_removes_old_shards_only(tmp_path):
    out = tmp_path / "ds"
    _synth(out, 8)
    assert sorted(p.name for p in (out / "train").glob("*.h5")) == ["train_000.h5", "train_001.h5"]
    foreign = out / "train" / "mine.h5"
    foreign.write_bytes(b"a file capslight did not write")
    s = _synth(out, 4)
    assert s["shards_removed"] == 1 and s["shards_skipped"] == 1
    assert sorted(p.name for p in (out / "train").glob("*.h5")) == ["mine.h5", "train_000.h5"]
    foreign.unlink()
    assert len(PosePairDataset(out / "train", image_size=(48, 64), num_queries=8)) == 4


def test_killed_synth_is_refused_by_check_and_loader(tmp_path, monkeypatch):
    out = tmp_path / "ds"
    real = synth_mod.build_synth_shard
    calls = []

    def killed_after_one(*a, **k):
        if calls:
            raise KeyboardInterrupt  # the build is killed while writing its second shard
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(synth_mod, "build_synth_shard", killed_after_one)
    with pytest.raises(KeyboardInterrupt):
        _synth(out, 8)
    monkeypatch.undo()
    first = out / "train" / "train_000.h5"
    assert first.is_file() and not (out / ".complete").exists()
    assert _keys(check_shard(first)) == {"attrs/manifest"}
    with pytest.raises(ShardError, match=r"incomplete build: its manifest .*\.complete is missing"):
        PosePairDataset(out / "train", image_size=(48, 64), num_queries=8)
    assert main(["check", f"path={out}"]) == 1
    _synth(out, 8)  # rerunning completes it
    assert check_shard(first) == [] and main(["check", f"path={out}"]) == 0
    # A shard copied in from another build is not in the manifest: refused.
    shutil.copy(first, out / "train" / "train_009.h5")
    assert _keys(check_shard(out / "train" / "train_009.h5")) == {"attrs/manifest"}
    # A shard copied out of its build folder stands alone.
    alone = tmp_path / "alone"
    alone.mkdir()
    shutil.copy(first, alone / "x.h5")
    assert check_shard(alone / "x.h5") == []


_HOLD_BUILD = """
import sys, time
from pathlib import Path
from capslight.data.synth import build as synth
out, ready, go = (Path(a) for a in sys.argv[1:4])
real = synth.build_synth_shard

def held(*a, **k):  # the build holds its folder: it says so and waits to be let go
    ready.touch()
    while not go.exists():
        time.sleep(0.05)
    return real(*a, **k)

synth.build_synth_shard = held
synth.build_synth_dataset(out, seed=0, splits={"train": 4}, pairs_per_shard=4, num_keypoints=32, progress=False,
                          image_size=(48, 64))
"""


def test_a_second_concurrent_synth_build_into_one_folder_refuses_naming_the_holder(tmp_path):
    import os
    import subprocess
    import sys
    import time

    import capslight

    out, ready, go = tmp_path / "ds", tmp_path / "ready", tmp_path / "go"
    src = str(Path(capslight.__file__).resolve().parents[1])  # the children import this very capslight
    env = {**os.environ, "HDF5_USE_FILE_LOCKING": "FALSE", "OMP_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join([src, *filter(None, [os.environ.get("PYTHONPATH")])])}
    first = subprocess.Popen([sys.executable, "-c", _HOLD_BUILD, str(out), str(ready), str(go)], env=env,
                             stderr=subprocess.PIPE, text=True)
    try:
        for _ in range(2400):  # a guard against a hung child, not a timing assertion
            if ready.exists() or first.poll() is not None:
                break
            time.sleep(0.05)
        assert ready.exists(), first.stderr.read() if first.poll() is not None else "first build never started"
        second = subprocess.run([sys.executable, "-m", "capslight.data.cli", "synth", f"out={out}", "pairs=4",
                                 "height=48", "width=64", "pairs_per_shard=4", "keypoints=32", "splits=train",
                                 "workers=1"], env=env, capture_output=True, text=True, timeout=600)
        assert second.returncode == 1, second.stderr
        assert f"out={out} is being built by another capslight-data synth (pid {first.pid} on " in second.stderr
        assert len(second.stderr.strip().splitlines()) == 1
    finally:
        go.touch()
        rc = first.wait(timeout=600)
    assert rc == 0, first.stderr.read()
    assert main(["check", f"path={out}"]) == 0  # the build that reported success left a folder check passes
    again = subprocess.run([sys.executable, "-m", "capslight.data.cli", "synth", f"out={out}", "pairs=4",
                            "height=48", "width=64", "pairs_per_shard=4", "keypoints=32", "splits=train"],
                           env=env, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr  # the lock went with the process that held it
    assert "1 shard(s) kept from an earlier run" in again.stdout


# -- item 12: messages ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("arg", ["height=0", "width=-3", "workers=0", "keypoints=-1"])
def test_synth_bad_args_one_clear_line(tmp_path, capsys, arg):
    assert main(["synth", f"out={tmp_path / 'x'}", "pairs=4", arg]) != 0
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert arg.split("=")[0] in err or "image_size" in err
    assert not (tmp_path / "x").exists()  # refused before anything is written


def test_a_second_writer_of_the_same_shards_is_refused_naming_the_first(tmp_path):
    """While one conversion writes out/<name>_*.h5, a second one of the same shards (here: the same pairs file,
    changed, so it would rewrite them) is refused naming the holder, and touches nothing; the shard folder gets no
    lock file; once the first is done the second goes through."""
    import os

    from capslight.data.folder_lock import exclusive_lock
    from capslight.data.shard_build import shard_lock_path

    img, names, recs = _pairs_setup(tmp_path)
    write_pairs_file(tmp_path / "pairs.txt", recs)
    out, kw = tmp_path / "out", dict(num_keypoints=0, progress=False)
    (shard,) = convert_pairs_file(tmp_path / "pairs.txt", img, out, **kw)["shards"]
    name, before = shard.name.rsplit("_", 1)[0], shard.read_bytes()
    write_pairs_file(tmp_path / "pairs.txt", recs[:2])
    with exclusive_lock(shard_lock_path(out, name), "held by this test"):
        with pytest.raises(ValueError, match=rf"{name}_\*\.h5 are being written by another conversion "
                                             rf"\(pid {os.getpid()} on .*; lock .*\); wait for it to finish"):
            convert_pairs_file(tmp_path / "pairs.txt", img, out, **kw)
        assert shard.read_bytes() == before
        other = tmp_path / "other"  # the same name into another folder is another writer's business
        convert_pairs_file(tmp_path / "pairs.txt", img, other, **kw)
    assert sorted(p.name for p in out.iterdir()) == [shard.name]
    convert_pairs_file(tmp_path / "pairs.txt", img, out, **kw)
    assert len(ShardReader(shard)) == 2


def test_converters_drop_pairs_without_baseline_naming_them(tmp_path, caplog):
    img, names, recs = _pairs_setup(tmp_path)
    R = np.eye(4)
    R[:3, :3] = cv2.Rodrigues(np.array([0.0, 0.2, 0.0]))[0]  # a pure rotation: no epipolar geometry
    recs[1] = PairRecord(recs[1].name0, recs[1].name1, 0, 0, K_GOOD, K_GOOD, R)
    recs.append(PairRecord(names[0], names[0], 0, 0, K_GOOD, K_GOOD, np.eye(4)))  # an image with itself
    write_pairs_file(tmp_path / "pairs.txt", recs)
    with caplog.at_level("WARNING"):
        s = convert_pairs_file(tmp_path / "pairs.txt", img, tmp_path / "out", num_keypoints=16, progress=False)
    assert s["pairs"] == 2 and s["dropped_degenerate"] == [
        f"{names[1]} - {names[2]}: degenerate baseline (no translation between the views)",
        f"{names[0]} - {names[0]}: a self pair (an image with itself)"]
    assert f"{names[1]} - {names[2]}: degenerate baseline" in caplog.text
    (shard,) = s["shards"]
    assert len(ShardReader(shard)) == 2 and check_shard(shard) == []
