"""``capslight-data corpus`` and ``corpus-root``: a root of scene folders -> per-scene SfM -> shards split by scene.

The scenes are rendered by the embedded generator (two scenes that register, one folder of noise that cannot), and
go through the real pycolmap SfM and the real HDF5 writer; the manifest is checked against real files, one of them
with a byte flipped.
"""

from __future__ import annotations

import io
import json

import cv2
import numpy as np
import pytest
import yaml
from omegaconf import OmegaConf

from capslight.config import TrainConfig
from capslight.data.check import check_shard
from capslight.data.cli import main
from capslight.data.corpus import (
    MANIFEST_FORMAT,
    build_root,
    choose_val_scenes,
    prepare_image,
    sha256_bytes,
    sha256_file,
    verify_root,
)
from capslight.data.datamodule import PosePairDataModule
from capslight.data.shards import ShardReader

N_VIEWS = 6
SIZE_HW = (240, 320)
OPTS = ["max_size=200", "min_shared=20"]


def _render_scene(folder, seed):
    """``N_VIEWS`` overlapping views of one synthetic scene (each view near the last) as PNG files."""
    from capslight.data.synth import SPLIT_PHOTOS, render_view, sample_camera, sample_scene

    folder.mkdir(parents=True)
    rng = np.random.default_rng(seed)
    scene = sample_scene(rng, SPLIT_PHOTOS["train"])
    K, T, where = sample_camera(rng, scene, SIZE_HW)
    for v in range(N_VIEWS):
        if v:
            _, T, where = sample_camera(rng, scene, SIZE_HW, near=where)
        img, _ = render_view(scene, K, T, SIZE_HW)
        cv2.imwrite(str(folder / f"view{v}.png"), cv2.cvtColor((img * 255 + 0.5).astype(np.uint8), cv2.COLOR_RGB2BGR))


@pytest.fixture(scope="module")
def corpus_root(tmp_path_factory):
    """``root/alpha/images/``, ``root/beta/`` (images directly in the scene folder) and ``root/bad/images/`` (noise:
    SfM reconstructs nothing)."""
    root = tmp_path_factory.mktemp("corpus") / "root"
    _render_scene(root / "alpha" / "images", 0)
    _render_scene(root / "beta", 5)
    (root / "bad" / "images").mkdir(parents=True)
    for i in range(3):
        noise = np.random.default_rng(10 + i).integers(0, 256, (*SIZE_HW, 3), dtype=np.uint8)
        cv2.imwrite(str(root / "bad" / "images" / f"noise{i}.png"), noise)
    return root


@pytest.fixture(scope="module")
def built(corpus_root, tmp_path_factory):
    out = tmp_path_factory.mktemp("corpus_out") / "out"
    rc = main(["corpus", f"root={corpus_root}", f"out={out}", "val_scenes=beta", *OPTS])
    return out, rc


def _summary(out):
    return json.loads((out / "summary.json").read_text())


def _scenes_of(folder):
    names = set()
    for p in folder.glob("*.h5"):
        with ShardReader(p) as r:
            names.update(r.camera(j)["scene"] for j in range(r.num_images))
    return names


def test_corpus_builds_the_good_scenes_and_names_the_bad_one(built, capsys):
    out, rc = built
    assert rc == 0  # two of three scenes built: a partial corpus is still a corpus
    s = _summary(out)
    rows = {r["scene"]: r for r in s["scenes"]}
    assert set(rows) == {"alpha", "beta", "bad"}
    for name in ("alpha", "beta"):
        r = rows[name]
        assert r["status"] == "built" and r["photos"] == N_VIEWS and r["registered"] == N_VIEWS
        assert r["points3d"] > 100 and r["pairs"] > 0
    assert rows["bad"]["status"] == "failed" and "bad" in s["failed"]
    assert "no model" in rows["bad"]["error"]  # the photos error, passed on
    assert s["totals"]["pairs"] == rows["alpha"]["pairs"] + rows["beta"]["pairs"]
    md = (out / "summary.md").read_text()
    assert "| alpha | train | 6 | 6 |" in md and "| beta | val |" in md and "FAILED" in md


def test_corpus_splits_by_scene_and_is_trainable_and_checks(built):
    out, _ = built
    assert _scenes_of(out / "train") == {"alpha"}  # the validation scene's pairs never reach training
    assert _scenes_of(out / "val") == {"beta"}
    s = _summary(out)
    rows = {r["scene"]: r for r in s["scenes"]}
    for split, name in (("train", "alpha"), ("val", "beta")):
        n = 0
        for p in sorted((out / split).glob("*.h5")):
            assert check_shard(p) == []
            with ShardReader(p) as r:
                n += len(r)
        assert n == rows[name]["pairs"]  # every pair of the scene, none held back inside it
    cfg = OmegaConf.structured(TrainConfig)
    cfg.data.root = str(out)
    cfg.data.image_size, cfg.data.num_queries = [96, 128], 32
    dm = PosePairDataModule(cfg.data)
    dm.setup("fit")
    assert len(dm.train_set) == rows["alpha"]["pairs"] and len(dm.val_set) == rows["beta"]["pairs"]
    assert main(["check", f"path={out}/*/*.h5"]) == 0


def test_corpus_rerun_keeps_built_scenes_and_moves_splits_without_sfm(built, corpus_root, tmp_path):
    out, _ = built
    shard = next((out / "scenes" / "alpha" / "train").glob("*.h5"))
    before = shard.stat().st_mtime_ns
    # same options, other validation scene: nothing is rebuilt, the links move
    assert main(["corpus", f"root={corpus_root}", f"out={out}", "val_scenes=alpha", *OPTS]) == 0
    rows = {r["scene"]: r for r in _summary(out)["scenes"]}
    assert rows["alpha"]["status"] == rows["beta"]["status"] == "kept"
    assert rows["bad"]["status"] == "failed"  # a failure is retried (the photos may have been fixed)
    assert shard.stat().st_mtime_ns == before
    assert _scenes_of(out / "train") == {"beta"} and _scenes_of(out / "val") == {"alpha"}
    # another option changes every fingerprint: rebuilt
    assert main(["corpus", f"root={corpus_root}", f"out={out}", "val_scenes=beta", "max_size=180",
                 "min_shared=20"]) == 0
    rows = {r["scene"]: r for r in _summary(out)["scenes"]}
    assert rows["alpha"]["status"] == "built"
    with ShardReader(next((out / "train").glob("*.h5"))) as r:
        assert max(r.camera(0)["width"], r.camera(0)["height"]) <= 180
    assert _scenes_of(out / "train") == {"alpha"} and _scenes_of(out / "val") == {"beta"}


def test_corpus_rebuilds_a_scene_whose_photos_changed(corpus_root, tmp_path):
    root = tmp_path / "root"
    for name in ("alpha", "beta"):
        src = corpus_root / name / "images" if name == "alpha" else corpus_root / name
        (root / name).mkdir(parents=True)
        for p in src.glob("*.png"):
            (root / name / p.name).write_bytes(p.read_bytes())
    out = tmp_path / "out"
    assert main(["corpus", f"root={root}", f"out={out}", "val_scenes=beta", *OPTS]) == 0
    img = cv2.imread(str(root / "beta" / "view0.png"))
    img[0, 0] = 255 - img[0, 0]
    cv2.imwrite(str(root / "beta" / "view0.png"), img)
    assert main(["corpus", f"root={root}", f"out={out}", "val_scenes=beta", *OPTS]) == 0
    rows = {r["scene"]: r for r in _summary(out)["scenes"]}
    assert rows["alpha"]["status"] == "kept" and rows["beta"]["status"] == "built"


def test_corpus_exit_status_and_refusals(corpus_root, tmp_path, capsys):
    only_bad = tmp_path / "only_bad"
    (only_bad / "bad").mkdir(parents=True)
    (only_bad / "bad" / "one.png").write_bytes((corpus_root / "alpha" / "images" / "view0.png").read_bytes())
    assert main(["corpus", f"root={only_bad}", f"out={tmp_path / 'o1'}", *OPTS]) == 1
    err = capsys.readouterr().err
    assert "FAILED scene bad" in err and "only one image" in err and "no scene was built" in err
    # foreign shards in out/train would be trained on: refused, nothing deleted
    out = tmp_path / "o2"
    (out / "train").mkdir(parents=True)
    (out / MARKER_NAME).write_text(json.dumps({"command": "capslight-data corpus", "scenes": {}, "placed": []}))
    (out / "train" / "mine.h5").write_bytes(b"not ours")
    assert main(["corpus", f"root={corpus_root}", f"out={out}", *OPTS]) == 1
    assert "train/mine.h5" in capsys.readouterr().err and (out / "train" / "mine.h5").read_bytes() == b"not ours"
    # a folder of other files without the marker: refused
    other = tmp_path / "o3"
    other.mkdir()
    (other / "notes.txt").write_text("keep me")
    assert main(["corpus", f"root={corpus_root}", f"out={other}", *OPTS]) == 1
    assert "no readable .capslight-corpus.json" in capsys.readouterr().err
    assert main(["corpus", f"root={corpus_root}", f"out={tmp_path / 'o4'}", "val_scenes=nope"]) == 1
    assert "no scene folder nope" in capsys.readouterr().err
    assert main(["corpus", f"root={corpus_root}", f"out={corpus_root / 'alpha' / 'out'}"]) == 1
    assert "must not contain each other" in capsys.readouterr().err


MARKER_NAME = ".capslight-corpus.json"


def test_choose_val_scenes_is_seeded_and_by_scene():
    scenes = [f"s{i}" for i in range(10)]
    a = choose_val_scenes(scenes, None, 0.2, seed=1)
    assert len(a) == 2 and a == choose_val_scenes(scenes, None, 0.2, seed=1)
    assert choose_val_scenes(scenes[:2], None, 0.01) != []  # at least one when the fraction is above 0
    assert choose_val_scenes(scenes, None, 0.0) == []
    with pytest.raises(ValueError, match="not both"):
        choose_val_scenes(scenes, ("s1",), 0.2)
    with pytest.raises(ValueError, match="every scene"):
        choose_val_scenes(scenes[:2], ("s0", "s1"), None)


def test_prepare_image_turns_by_exif_shrinks_and_keeps_exif():
    from PIL import Image

    img = Image.fromarray(np.random.default_rng(0).integers(0, 256, (300, 2000, 3), dtype=np.uint8))
    exif = Image.Exif()
    exif[0x0112] = 6  # rotate 90 degrees clockwise to view
    exif[0x010F] = "capslight-test-camera"  # Make
    buf = io.BytesIO()
    img.save(buf, "JPEG", exif=exif.tobytes())
    out = prepare_image(buf.getvalue(), max_side=1024)
    im = Image.open(io.BytesIO(out))
    assert im.format == "JPEG" and im.size == (154, 1024)  # turned upright: the 2000 px side is now the height
    e = im.getexif()
    assert e[0x0112] == 1 and e[0x010F] == "capslight-test-camera"
    assert prepare_image(buf.getvalue(), max_side=1024) == out  # deterministic: the manifest's sha256 holds


def _manifest(corpus_root, sources, tmp_path):
    """A manifest of scene alpha whose source is ``sources/owner/repo/views/*.png``."""
    images = []
    (sources / "owner" / "repo" / "views").mkdir(parents=True)
    for p in sorted((corpus_root / "alpha" / "images").glob("*.png")):
        data = p.read_bytes()
        (sources / "owner" / "repo" / "views" / p.name).write_bytes(data)
        images.append({"file": p.stem + ".jpg", "path": f"views/{p.name}", "source_sha256": sha256_bytes(data),
                       "sha256": sha256_bytes(prepare_image(data, 1024, 92))})
    doc = {"format": MANIFEST_FORMAT, "version": 1, "prepare": {"max_side": 1024, "quality": 92},
           "sources": {"owner/repo": {"commit": "0" * 40, "licence": "test"}},
           "scenes": {"alpha": {"source": "owner/repo", "images": images}}}
    path = tmp_path / "manifest.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path, images


def _flip(path, at=100):
    b = bytearray(path.read_bytes())
    b[at] ^= 0x01
    path.write_bytes(bytes(b))


def test_corpus_root_rebuilds_from_a_manifest_and_names_a_flipped_byte(corpus_root, tmp_path, capsys):
    sources, root = tmp_path / "sources", tmp_path / "root"
    manifest, images = _manifest(corpus_root, sources, tmp_path)
    assert main(["corpus-root", f"manifest={manifest}", f"sources={sources}", f"root={root}"]) == 0
    assert sorted(p.name for p in (root / "alpha" / "images").iterdir()) == sorted(i["file"] for i in images)
    assert all(sha256_file(root / "alpha" / "images" / i["file"]) == i["sha256"] for i in images)
    assert verify_root(manifest, root) == []
    assert build_root(manifest, sources, root)["kept"] == len(images)  # a rerun keeps what is right
    # a flipped byte in a prepared file: named by verify
    _flip(root / "alpha" / "images" / "view2.jpg")
    assert main(["corpus-root", f"manifest={manifest}", f"root={root}", "verify_only=true"]) == 1
    err = capsys.readouterr().err
    assert "view2.jpg: sha256" in err and "view1.jpg" not in err
    # a flipped byte in a source file: named, its prepared file not written
    (root / "alpha" / "images" / "view2.jpg").unlink()
    _flip(sources / "owner" / "repo" / "views" / "view2.png", at=200)
    r = build_root(manifest, sources, root)
    assert len(r["problems"]) == 1 and "views/view2.png: source sha256" in r["problems"][0]
    assert not (root / "alpha" / "images" / "view2.jpg").exists()
    # an image the manifest does not list would be trained on: named
    (root / "alpha" / "images" / "extra.jpg").write_bytes(b"x")
    assert any("extra.jpg: not in the manifest" in p for p in verify_root(manifest, root))


def test_the_shipped_manifest_is_well_formed():
    from pathlib import Path

    from capslight.data.corpus import load_manifest

    doc = load_manifest(Path(__file__).parents[2] / "conf" / "corpus" / "real_v1.yaml")
    files = [(s, i["file"]) for s, sc in doc["scenes"].items() for i in sc["images"]]
    assert len(files) == len(set(files)) >= 96
    assert set(doc["val_scenes"]) <= set(doc["scenes"])
    for src in doc["sources"].values():
        assert len(src["commit"]) == 40 and src["licence"]
    # none of the evaluation scenes (shared/data/{homography,pose,sfm}) nor their datasets
    banned = ("hpatches", "strecha", "fountain", "herz", "sacre", "leuven", "boat", "graffiti", "scannet",
              "yfcc", "phototourism", "oxford")
    text = json.dumps(doc).lower()
    assert not [b for b in banned if b in text]
