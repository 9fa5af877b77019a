"""The prediction cache: reuse and invalidation by config, by file content and by code, atomic entries (a killed
writer leaves no half entry), unreadable entries recomputed, two concurrent evaluations on one cache, errors that
name the cache."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import cv2
import numpy as np
import pytest

from capslight.benchmarks.cache import CacheError, PredictionCache, code_identity
from capslight.benchmarks.hpatches import evaluate_hpatches
from capslight.features.classical import SiftMethod

REPO = Path(__file__).resolve().parents[2]


def _texture(h, w, seed):
    rng = np.random.default_rng(seed)
    img = np.zeros((h, w, 3), np.float32)
    for s in (4, 16):
        n = rng.random((h // s + 2, w // s + 2, 3)).astype(np.float32)
        img += cv2.resize(n, (w + 2 * s, h + 2 * s), interpolation=cv2.INTER_CUBIC)[s : s + h, s : s + w]
    return ((img - img.min()) / (img.max() - img.min()) * 255).astype(np.uint8)


@pytest.fixture
def hpatches(tmp_path):
    """Three HPatches-layout sequences (``i_`` / ``v_``) of 96x128 textures, translations as homographies."""
    root = tmp_path / "hp"
    for s, name in enumerate(("i_a", "v_b", "v_c")):
        d = root / name
        d.mkdir(parents=True)
        base = _texture(96, 128, s)
        cv2.imwrite(str(d / "1.ppm"), base)
        for k in range(2, 7):
            H = np.array([[1, 0, k], [0, 1, -k], [0, 0, 1]], np.float64)
            cv2.imwrite(str(d / f"{k}.ppm"), cv2.warpPerspective(base, H, (128, 96)))
            np.savetxt(d / f"H_1_{k}", H)
    return root


def _arrays(v):
    return {"keypoints": np.full((3, 2), v, np.float32), "descriptors": np.full((3, 4), v, np.float32)}


def test_reuse_and_invalidation_by_config_and_source(tmp_path):
    src = tmp_path / "img.png"
    src.write_bytes(b"image one")
    calls = []

    def compute():
        calls.append(1)
        return _arrays(len(calls))

    with PredictionCache(tmp_path / "c", "fp1") as c:
        a = c.features("seq/1", compute, source=src)
        b = c.features("seq/1", compute, source=src)
        assert (c.hits, c.misses) == (1, 1)
    np.testing.assert_array_equal(a["descriptors"], b["descriptors"])
    with PredictionCache(tmp_path / "c", "fp1") as c:  # a new run: from disk
        np.testing.assert_array_equal(c.features("seq/1", compute, source=src)["keypoints"], a["keypoints"])
    assert len(calls) == 1
    with PredictionCache(tmp_path / "c", "fp2") as c:  # config changed: recomputed
        c.features("seq/1", compute, source=src)
    assert len(calls) == 2
    # the image replaced in place by one of the same size, its mtime put back: the content decides
    st = src.stat()
    src.write_bytes(b"image two")
    os.utime(src, ns=(st.st_atime_ns, st.st_mtime_ns))
    with PredictionCache(tmp_path / "c", "fp2") as c:
        assert c.features("seq/1", compute, source=src)["keypoints"][0, 0] == 3
        assert c.misses == 1
        m = c.matches("seq/1_2", lambda: np.array([[0, 1], [2, 2]]), source=(src, src))
        assert c.matches("seq/1_2", lambda: np.zeros((0, 2), int), source=(src, src)).tolist() == m.tolist()
    with pytest.raises(ValueError, match="must be a non-empty relative name"):
        PredictionCache(tmp_path / "c", "fp").features("/abs", compute)


def test_replaced_image_is_not_served_from_the_cache(hpatches, tmp_path):
    """Benchmark level: an image replaced in place (same size and mtime) gives the uncached result, not the old."""
    sift = SiftMethod(max_keypoints=300)
    with PredictionCache(tmp_path / "c", "sift") as c:
        evaluate_hpatches(hpatches, sift, cache=c, progress=False)
    img = hpatches / "v_b" / "3.ppm"
    st = img.stat()
    cv2.imwrite(str(img), _texture(96, 128, 99))  # another picture of the same size: H_1_3 no longer holds
    os.utime(img, ns=(st.st_atime_ns, st.st_mtime_ns))
    with PredictionCache(tmp_path / "c", "sift") as c:
        cached = evaluate_hpatches(hpatches, sift, cache=c, progress=False)
        assert c.misses == 1 + 1  # the image and its one pair (1, 3); everything else from the cache
    fresh = evaluate_hpatches(hpatches, sift, progress=False)
    assert cached["per_pair"] == fresh["per_pair"]
    assert [p["accuracy"][2] for p in fresh["per_pair"] if p["sequence"] == "v_b" and p["k"] == 3] < [0.5]


def test_unreadable_entries_are_recomputed(tmp_path):
    """A truncated entry and one without its descriptors (the old ``KeyError: 'descriptors'``) are detected."""
    with PredictionCache(tmp_path / "c", "fp") as c:
        c.features("a", lambda: _arrays(1))
        c.features("b", lambda: _arrays(1))
    entry_a, entry_b = c._entry("features", "a"), c._entry("features", "b")
    data = entry_a.read_bytes()
    entry_a.write_bytes(data[: len(data) // 2])
    with np.load(entry_b) as z:  # an entry whose arrays are not all there
        np.savez(entry_b, __id__=z["__id__"], __names__=z["__names__"], keypoints=z["keypoints"])
    with PredictionCache(tmp_path / "c", "fp") as c:
        for key in ("a", "b"):
            np.testing.assert_array_equal(c.features(key, lambda: _arrays(2))["descriptors"], _arrays(2)["descriptors"])
        assert (c.repaired, c.misses, c.hits) == (2, 2, 0)
        assert c.features("a", lambda: _arrays(3))["keypoints"][0, 0] == 2  # repaired entries are whole again


def test_killed_writer_leaves_no_half_entry(tmp_path):
    """A process killed (SIGKILL) in the middle of writing an entry: the entry is absent, not half there."""
    script = textwrap.dedent(f"""
        import os, signal
        import numpy as np
        from capslight.benchmarks.cache import PredictionCache
        c = PredictionCache({str(tmp_path / 'c')!r}, "fp")
        c.features("done", lambda: {{"keypoints": np.ones((5, 2), np.float32)}})
        def dying_savez(f, **arrays):
            f.write(b"PK\\x03\\x04 half of an entry")
            f.flush()
            os.kill(os.getpid(), signal.SIGKILL)
        np.savez = dying_savez
        c.features("killed", lambda: {{"keypoints": np.ones((5, 2), np.float32)}})
    """)
    r = subprocess.run([sys.executable, "-c", script], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode == -9, r.stderr
    c = PredictionCache(tmp_path / "c", "fp")
    assert not c._entry("features", "killed").exists()
    assert len(list((tmp_path / "c" / "features").glob(".*.tmp"))) == 1  # the dead writer's temporary file
    c.features("done", lambda: pytest.fail("a complete entry must be reused"))
    c.features("killed", lambda: {"keypoints": np.zeros((1, 2), np.float32)})
    assert (c.hits, c.misses, c.repaired) == (1, 1, 0)


@pytest.mark.parametrize("locking", ["TRUE", "FALSE"])
def test_two_concurrent_evaluations_share_one_cache(hpatches, tmp_path, locking):
    """Two capslight-eval processes on one cache, started together (HDF5 file locking on and off, as on NFS):
    both succeed with the same results, and a third run finds every entry whole."""
    cache_dir = tmp_path / "cache"
    env = {**os.environ, "HDF5_USE_FILE_LOCKING": locking, "OMP_NUM_THREADS": "1"}
    procs = [subprocess.Popen(
        [sys.executable, "-m", "capslight.benchmarks.cli", "benchmark=hpatches", f"benchmark.root={hpatches}",
         "method=sift", "method.max_keypoints=300", f"cache.dir={cache_dir}", "plots=false", "progress=false",
         f"hydra.run.dir={tmp_path / f'run{i}'}"], cwd=REPO, env=env, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True) for i in range(2)]
    outs = [p.communicate(timeout=300)[0] for p in procs]
    for p, out in zip(procs, outs):
        assert p.returncode == 0, out[-3000:]
    res = [json.loads((tmp_path / f"run{i}" / "results.json").read_text())["results"]["sift"] for i in range(2)]
    assert res[0]["mma"] == res[1]["mma"]
    (folder,) = (cache_dir / "hpatches").iterdir()
    assert len(list((folder / "features").glob("*.npz"))) == 18 and len(list((folder / "matches").glob("*.npz"))) == 15
    assert not list(folder.rglob("*.tmp"))
    # a third evaluation, in this process: every entry is read back whole, nothing is recomputed
    fp = json.loads((folder / "config.json").read_text())
    assert fp["method"]["name"] == "sift"
    from capslight.benchmarks.base import RunContext
    from capslight.benchmarks.hpatches import HPatchesConfig

    ctx = RunContext(match_kwargs={"ratio": None, "max_distance": None}, cache_dir=str(cache_dir))
    with ctx.cache(HPatchesConfig(root=str(hpatches)), SiftMethod(max_keypoints=300)) as c:
        third = evaluate_hpatches(hpatches, SiftMethod(max_keypoints=300), cache=c, progress=False)
        assert (c.hits, c.misses, c.repaired) == (18 + 15, 0, 0)
    assert third["mma"] == res[0]["mma"]


def test_code_identity_follows_every_module_of_the_package(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "model.py").write_text("SCALE = 1.0\n")
    (pkg / "notes.txt").write_text("not code")
    first = code_identity(pkg)
    assert code_identity(pkg) == first  # deterministic
    assert "opencv " + cv2.__version__ in first and "torch " in first  # the libraries whose output is cached
    (pkg / "notes.txt").write_text("still not code")
    assert code_identity(pkg) == first
    (pkg / "sub" / "model.py").write_text("SCALE = 2.0\n")  # an edit deep in the package
    edited = code_identity(pkg)
    assert edited != first
    (pkg / "sub" / "model.py").rename(pkg / "sub" / "net.py")  # same bytes, another module
    assert code_identity(pkg) not in (first, edited)
    with pytest.raises(ValueError, match=r"no \.py files under .*empty"):
        code_identity(tmp_path / "empty")
    # the installed package is what the evaluation keys on by default
    import capslight

    assert code_identity() == code_identity(Path(capslight.__file__).parent)


def test_changed_code_gets_a_new_cache_folder(hpatches, tmp_path, monkeypatch):
    """Predictions cached by other code are not served: the code identity is part of the folder's key, and the
    old folder stays where it is (nothing deleted)."""
    import capslight.benchmarks.base as base
    from capslight.benchmarks.base import RunContext
    from capslight.benchmarks.hpatches import HPatchesConfig

    ctx = RunContext(match_kwargs={"ratio": None, "max_distance": None}, cache_dir=str(tmp_path / "cache"))
    cfg, method = HPatchesConfig(root=str(hpatches)), SiftMethod(max_keypoints=50)
    lookups = []
    for code in ("code as it was", "code as it was", "code since edited"):
        monkeypatch.setattr(base, "code_identity", lambda code=code: code)
        with ctx.cache(cfg, method) as c:
            c.features("v_b/1", lambda: _arrays(1.0))
            lookups.append((c.path, c.hits, c.misses))
    assert lookups[0] == (lookups[1][0], 0, 1) and lookups[1][1:] == (1, 0)
    assert lookups[2][0] != lookups[0][0] and lookups[2][1:] == (0, 1)
    assert {p.name for p in (tmp_path / "cache" / "hpatches").iterdir()} == {lookups[0][0].name, lookups[2][0].name}
    assert json.loads((lookups[2][0] / "config.json").read_text())["code"] == "code since edited"


def test_cache_errors_name_the_cache_and_the_way_out(tmp_path):
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("a file where the cache folder should be")
    with pytest.raises(CacheError, match=r"not_a_folder.*cache\.dir=.*cache\.enabled=false"):
        PredictionCache(blocker / "hpatches", "fp")
    c = PredictionCache(tmp_path / "c", "fp")
    (tmp_path / "c" / "features").rmdir()
    (tmp_path / "c" / "features").write_text("")  # the folder replaced by a file mid-run
    with pytest.raises(CacheError, match=r"prediction cache .*/c: cannot write .*cache\.enabled=false"):
        c.features("a", lambda: _arrays(1))


def test_eval_cli_cache_error_names_the_cache(hpatches, tmp_path):
    from hydra import compose, initialize_config_dir

    from capslight.benchmarks.cli import CONF_DIR, run_eval

    blocker = tmp_path / "blocker"
    blocker.write_text("")
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("eval", overrides=["benchmark=hpatches", f"benchmark.root={hpatches}", "method=sift",
                                         f"cache.dir={blocker}", "plots=false", "progress=false",
                                         f"output_dir={tmp_path / 'out'}"])
    with pytest.raises(CacheError, match=rf"{blocker}.*cache\.enabled=false"):
        run_eval(cfg)
