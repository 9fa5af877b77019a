"""Your own photos -> SfM (pycolmap) -> pose shards -> fine-tuning from a checkpoint (``init_from``).

The photos are views of one scene rendered by the embedded generator (exact poses known), so the SfM poses can be
checked against the truth; bad folders must fail naming the folder or the files; ``init_from`` must load exactly the
checkpoint's weights and refuse a checkpoint of another network.
"""

from __future__ import annotations

import itertools
import json
import re

import cv2
import numpy as np
import pytest
import torch

from capslight.data.cli import main
from capslight.data.photos import (
    PhotosError,
    check_shard_against_points,
    list_images,
    photos_to_shards,
    read_points,
    sfm_matches,
)
from capslight.data.shards import ShardReader, rotation_angle_deg
from capslight.training.init_from import InitFromError, adopt_checkpoint_model, load_init_weights

N_VIEWS = 8
SIZE_HW = (240, 320)


@pytest.fixture(scope="module")
def scene_photos(tmp_path_factory):
    """``N_VIEWS`` overlapping views of one synthetic scene (one camera, each view near the last), PNG, plus the true
    world-to-camera poses by file name; and a noise image that cannot register."""
    from capslight.data.synth import SPLIT_PHOTOS, render_view, sample_camera, sample_scene

    folder = tmp_path_factory.mktemp("photos") / "images"
    folder.mkdir()
    rng = np.random.default_rng(0)
    scene = sample_scene(rng, SPLIT_PHOTOS["train"])
    K, T, where = sample_camera(rng, scene, SIZE_HW)
    truth = {}
    for v in range(N_VIEWS):
        if v:
            _, T, where = sample_camera(rng, scene, SIZE_HW, near=where)
        img, _ = render_view(scene, K, T, SIZE_HW)
        name = f"view{v}.png"
        cv2.imwrite(str(folder / name), cv2.cvtColor((img * 255 + 0.5).astype(np.uint8), cv2.COLOR_RGB2BGR))
        truth[name] = T
    noise = np.random.default_rng(1).integers(0, 256, (*SIZE_HW, 3), dtype=np.uint8)
    cv2.imwrite(str(folder / "zz_noise.png"), noise)
    return folder, truth


@pytest.fixture(scope="module")
def photos_out(scene_photos, tmp_path_factory):
    folder, _ = scene_photos
    out = tmp_path_factory.mktemp("photos_out")
    # max_size below the image size: the shards' K and the SfM points must follow the resize
    rc = main(["photos", f"images={folder}", f"out={out}", "max_size=200", "min_shared=20"])
    assert rc == 0
    return out


def test_photos_registers_the_scene_and_names_what_does_not(photos_out, scene_photos, capsys):
    s = json.loads((photos_out / "summary.json").read_text())
    assert s["images"] == N_VIEWS + 1
    assert s["registered"] == N_VIEWS
    assert s["unregistered"] == ["zz_noise.png"]
    assert s["matching"] == "exhaustive"
    assert s["pairs"]["train"] > 0 and s["pairs"]["val"] >= 1
    assert s["points3d"] > 100 and s["mean_track_length"] > 2
    assert s["rotation_deg"]["max"] <= 80
    assert s["scene"] == scene_photos[0].parent.name  # the folder is called images: its parent names the scene


def test_photos_poses_match_the_truth(photos_out, scene_photos):
    _, truth = scene_photos
    poses = {}
    for split in ("train", "val"):
        for p in sorted((photos_out / split).glob("*.h5")):
            with ShardReader(p) as r:
                assert r.attrs["source"] == "photos"
                for j in range(r.num_images):
                    c = r.camera(j)
                    assert max(c["width"], c["height"]) <= 200
                    poses[c["name"]] = c["T_w2c"]
    assert set(poses) == set(truth)
    errs = []
    for a, b in itertools.combinations(sorted(poses), 2):
        R_sfm = poses[b][:3, :3] @ poses[a][:3, :3].T
        R_true = truth[b][:3, :3] @ truth[a][:3, :3].T
        errs.append(rotation_angle_deg(R_sfm @ R_true.T))
    assert max(errs) < 1.0, errs  # SfM is up to a similarity; relative rotations are invariant to it


def test_photos_points_are_ground_truth_for_the_stored_images(photos_out):
    pts = read_points(photos_out / "sfm" / "points.h5")
    with ShardReader(sorted((photos_out / "train").glob("*.h5"))[0]) as r:
        p = r.pair(0)
        c0, c1 = r.camera(p["image0"]), r.camera(p["image1"])
    m = sfm_matches(pts, c0["name"], c1["name"])
    assert m.shape[1] == 4 and len(m) >= 20
    for xy, c in ((m[:, :2], c0), (m[:, 2:], c1)):
        assert (xy >= -0.5).all() and (xy[:, 0] <= c["width"] - 0.5).all() and (xy[:, 1] <= c["height"] - 0.5).all()
    for split in ("train", "val"):
        for shard in (photos_out / split).glob("*.h5"):
            chk = check_shard_against_points(shard, photos_out / "sfm" / "points.h5")
            assert chk["pairs"] > 0 and chk["median_sampson_px"] < 0.5, chk
    with pytest.raises(KeyError, match="zz_noise.png"):
        sfm_matches(pts, c0["name"], "zz_noise.png")


def test_check_validates_the_photos_output_and_its_sfm_points(photos_out, tmp_path, capsys):
    import shutil

    import h5py

    assert main(["check", f"path={photos_out}"]) == 0
    out = " ".join(capsys.readouterr().out.split())  # rich wraps the table titles
    assert "(SfM points of capslight-data photos)" in out  # recognised and validated, not refused as a bad shard
    bad = tmp_path / "points.h5"
    shutil.copy(photos_out / "sfm" / "points.h5", bad)
    with h5py.File(bad, "a") as f:
        xy = f["obs/xy"][()]
        xy[5] = np.nan
        f["obs/xy"][...] = xy
        del f["obs/point3d"]
        f["obs/point3d"] = np.zeros(3, np.int64)
    assert main(["check", f"path={bad}"]) == 1
    err = capsys.readouterr().err
    assert f"BAD {bad} [obs/xy] 1 non-finite observation(s)" in err
    assert f"BAD {bad} [obs/point3d] shape (3,)" in err


def test_info_lists_the_photos_shards_and_names_the_sfm_points(photos_out, capsys):
    assert main(["info", f"path={photos_out}"]) == 0
    out = capsys.readouterr().out
    points = photos_out / "sfm" / "points.h5"
    assert f"{points}: SfM points of capslight-data photos, not a shard" in out
    assert "TOTAL" in out and "capslight shards" in out
    assert main(["info", f"path={points}"]) == 2  # nothing but points: no shard to list
    assert "no shard found (only SfM points files" in capsys.readouterr().err


def test_a_duplicate_photo_gives_no_degenerate_pair(scene_photos, tmp_path, capsys):
    from capslight.data.dataset import PosePairDataset

    folder, _ = scene_photos
    images = tmp_path / "dup"
    images.mkdir()
    for p in sorted(folder.glob("view*.png")):
        (images / p.name).write_bytes(p.read_bytes())
    (images / "view3_copy.png").write_bytes((folder / "view3.png").read_bytes())  # byte-identical: one pose in SfM
    out = tmp_path / "out"
    assert main(["photos", f"images={images}", f"out={out}", "max_size=160", "min_shared=20"]) == 0
    printed = capsys.readouterr().out
    s = json.loads((out / "summary.json").read_text())
    assert len(s["dropped_degenerate"]) == 1, s["dropped_degenerate"]
    assert re.match(r"view3(_copy)?\.png - view3(_copy)?\.png: degenerate baseline", s["dropped_degenerate"][0])
    assert "DROPPED pairs without baseline (1" in printed
    names = set()
    for shard in sorted([*out.glob("train/*.h5"), *out.glob("val/*.h5")]):
        with ShardReader(shard) as r:
            for i in range(len(r)):
                p = r.pair(i)
                names.add(frozenset((r.camera(p["image0"])["name"], r.camera(p["image1"])["name"])))
    assert frozenset(("view3.png", "view3_copy.png")) not in names
    assert any("view3_copy.png" in n for n in names)  # the copy's pairs with the other views stay
    assert main(["check", f"path={out}"]) == 0
    ds = PosePairDataset(out / "train", image_size=(96, 128), num_queries=8, max_bad_fraction=0.0)
    assert all(ds[i]["pair_id"] for i in range(len(ds)))


def test_photos_refuses_a_used_out_folder_unless_overwrite(photos_out, scene_photos, capsys):
    folder, _ = scene_photos
    assert main(["photos", f"images={folder}", f"out={photos_out}"]) == 1
    assert "is not empty" in capsys.readouterr().err


def _tree(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("layout", ["same", "images_inside_out", "out_inside_images"])
def test_photos_refuses_an_out_folder_that_overlaps_the_photos_and_deletes_nothing(scene_photos, tmp_path, layout,
                                                                                   capsys):
    # the reported case: photos in D/train and D/val, images=D out=D overwrite=true deleted both photo folders
    folder, _ = scene_photos
    root = tmp_path / "D"
    for split, names in (("train", ["view0.png", "view1.png", "view2.png"]), ("val", ["view3.png", "view4.png"])):
        (root / split).mkdir(parents=True)
        for n in names:
            (root / split / n).write_bytes((folder / n).read_bytes())
    before = _tree(root)
    images, out = {"same": (root, root), "images_inside_out": (root / "train", root),
                   "out_inside_images": (root, root / "out")}[layout]
    assert main(["photos", f"images={images}", f"out={out}", "overwrite=true"]) == 1
    err = capsys.readouterr().err
    assert f"out={out}" in err and ("images folder" in err or "inside" in err)
    assert _tree(root) == before


def test_photos_overwrite_replaces_only_its_own_output(scene_photos, tmp_path, capsys):
    folder, _ = scene_photos
    out = tmp_path / "out"
    # a folder of someone else's files: overwrite=true refuses it whole and deletes nothing
    (out / "train").mkdir(parents=True)
    (out / "train" / "mine.h5").write_bytes(b"a user's own file")
    (out / "notes.txt").write_text("keep me")
    before = _tree(out)
    assert main(["photos", f"images={folder}", f"out={out}", "overwrite=true"]) == 1
    assert "has no readable .capslight-photos.json" in capsys.readouterr().err
    assert _tree(out) == before
    # an earlier photos output with a file added by hand: refused, naming the file, nothing deleted
    fresh = tmp_path / "fresh"
    assert main(["photos", f"images={folder}", f"out={fresh}", "max_size=160", "min_shared=20"]) == 0
    marker = json.loads((fresh / ".capslight-photos.json").read_text())
    assert marker["complete"] and "summary.json" in marker["files"]
    assert set(marker["files"]) == set(_tree(fresh)) - {".capslight-photos.json"}
    (fresh / "train" / "added_by_hand.h5").write_bytes(b"not written by photos")
    before = _tree(fresh)
    assert main(["photos", f"images={folder}", f"out={fresh}", "overwrite=true"]) == 1
    err = capsys.readouterr().err
    assert "train/added_by_hand.h5" in err and "nothing was deleted" in err
    assert _tree(fresh) == before
    # without it, overwrite=true replaces the earlier output
    (fresh / "train" / "added_by_hand.h5").unlink()
    assert main(["photos", f"images={folder}", f"out={fresh}", "overwrite=true", "max_size=160",
                 "min_shared=20"]) == 0
    assert json.loads((fresh / ".capslight-photos.json").read_text())["complete"]
    assert (folder / "view0.png").is_file()


def test_photos_overwrite_after_a_failed_run(tmp_path, capsys):
    # a run that stopped early (no model) left its claimed folder; overwrite=true may clear what that run wrote
    folder = tmp_path / "imgs"
    folder.mkdir()
    for k in range(3):
        cv2.imwrite(str(folder / f"n{k}.png"), np.random.default_rng(k).integers(0, 256, (120, 160, 3), np.uint8))
    out = tmp_path / "out"
    assert main(["photos", f"images={folder}", f"out={out}"]) == 1
    assert "no model" in capsys.readouterr().err
    assert not json.loads((out / ".capslight-photos.json").read_text())["complete"]
    assert (out / "sfm" / "database.db").is_file()
    assert main(["photos", f"images={folder}", f"out={out}", "overwrite=true"]) == 1
    assert "no model" in capsys.readouterr().err  # it got as far as SfM again: the earlier files were cleared


@pytest.mark.parametrize("case", ["missing", "empty", "no_images", "one_image", "unreadable"])
def test_bad_folders_fail_naming_the_culprit(tmp_path, case, capsys):
    folder = tmp_path / "imgs"
    good = np.full((64, 64, 3), 128, np.uint8)
    if case != "missing":
        folder.mkdir()
    if case == "no_images":
        (folder / "notes.txt").write_text("not a photo")
    if case in ("one_image", "unreadable"):
        cv2.imwrite(str(folder / "a.png"), good)
    if case == "unreadable":
        cv2.imwrite(str(folder / "b.png"), good)
        (folder / "broken.jpg").write_bytes(b"\xff\xd8\xff not really a jpeg")
    expect = {"missing": "no such folder", "empty": "it is empty", "no_images": "notes.txt",
              "one_image": "only one image (a.png)", "unreadable": "cannot be decoded: broken.jpg"}[case]
    with pytest.raises(PhotosError, match=re.escape(str(folder))) as e:
        list_images(folder)
    assert expect in str(e.value)
    assert main(["photos", f"images={folder}", f"out={tmp_path / 'out'}"]) == 1
    err = capsys.readouterr().err
    assert expect in err and str(folder) in err
    assert not (tmp_path / "out" / "train").exists()  # nothing is written for a bad folder


def test_unrelated_photos_give_a_named_error(tmp_path):
    folder = tmp_path / "imgs"
    folder.mkdir()
    for k in range(3):
        cv2.imwrite(str(folder / f"n{k}.png"), np.random.default_rng(k).integers(0, 256, (120, 160, 3), np.uint8))
    with pytest.raises(PhotosError, match="no model"):
        photos_to_shards(folder, tmp_path / "out", progress=False)


# -- init_from -------------------------------------------------------------------------------------------------------
def _net(**backbone):
    from omegaconf import OmegaConf

    from capslight.config import ModelConfig
    from capslight.models.caps_net import CAPSNet

    cfg = OmegaConf.structured(ModelConfig)
    for k, v in backbone.items():
        cfg.backbone[k] = v
    return CAPSNet.from_config(cfg)


def _lightning_ckpt(path, net, coarse_dim=128, **model):
    # The layout Lightning writes: tensors under state_dict with the module's attribute prefix, the config beside
    # (``model``: more keys of its model config; a key left out is one the checkpoint's version did not have).
    torch.save({"state_dict": {f"net.{k}": v for k, v in net.state_dict().items()}, "global_step": 123,
                "optimizer_states": [], "hyper_parameters": {"cfg": {"model": {"backbone": {
                    "name": "resnet18", "coarse_dim": coarse_dim, "fine_dim": 128}, **model}}}}, path)


def _run_cfg(**top):
    from omegaconf import OmegaConf

    from capslight.config import TrainConfig

    cfg = OmegaConf.structured(TrainConfig)
    for k, v in top.items():
        cfg[k] = v
    return cfg


# The model of a `make train` checkpoint where experiment=finetune's schema defaults differ
TRAINED_MODEL = {"coarse_stride": 8, "input_norm": "instance", "descriptor_coarse_weight": 0.75,
                 "matching": {"window_frac": 0.25, "window_impl": "lowmem"},
                 "backbone": {"name": "resnet18", "coarse_dim": 128, "fine_dim": 128, "weights": "/gone/r18.pth"}}


def test_init_from_takes_the_checkpoints_network_and_names_each_change():
    """The same tensors compute another function at another coarse stride or input normalisation: the run must
    train the checkpoint's network, say where that overrode its config, and keep only how-it-runs keys."""
    cfg = _run_cfg()
    cfg.model.channels_last = False
    changed = adopt_checkpoint_model(cfg, {"hyper_parameters": {"cfg": {"model": TRAINED_MODEL}}}, "x.ckpt")
    assert changed == ["model.coarse_stride: 16 -> 8", "model.descriptor_coarse_weight: 1.0 -> 0.75",
                       "model.input_norm: 'imagenet' -> 'instance'", "model.matching.window_frac: 0.125 -> 0.25"]
    m = cfg.model
    assert (m.coarse_stride, m.input_norm, m.descriptor_coarse_weight, m.matching.window_frac) == (
        8, "instance", 0.75, 0.25)
    # the run's: the ImageNet file of the checkpoint's machine, the memory format, the window's implementation
    assert (m.backbone.weights, m.channels_last, m.matching.window_impl) == (None, False, "auto")
    assert m.pair_batchnorm == "separate" and m.decoder == "light"  # absent from the checkpoint: schema default
    assert adopt_checkpoint_model(cfg, {"hyper_parameters": {"cfg": {"model": TRAINED_MODEL}}}, "x.ckpt") == []
    bare = _run_cfg()
    assert adopt_checkpoint_model(bare, {"conv.weight": torch.zeros(1)}, "bare.pt") == []  # no config: the run's
    assert bare.model.coarse_stride == 16


def test_a_stored_config_is_read_as_data(monkeypatch):
    """as_data escapes every interpolation of a stored config, so OmegaConf reads each string as itself (with the
    backslashes before a ``${`` kept), and adopt_checkpoint_model never runs a resolver of the checkpoint's."""
    from omegaconf import OmegaConf

    from capslight.training.init_from import as_data

    monkeypatch.setenv("CAPSLIGHT_TEST_SECRET", "instance")
    tricky = ["${oc.env:CAPSLIGHT_TEST_SECRET}", "\\${oc.env:HOME}", "a\\b${x}", "x${a.b}y\\\\${c}", "plain\\",
              "no interpolation"]
    node = OmegaConf.create(as_data({"s": tricky, "n": {"t": tricky[0]}, "f": 1.5}))
    assert OmegaConf.to_container(node, resolve=True) == {"s": tricky, "n": {"t": tricky[0]}, "f": 1.5}
    cfg = _run_cfg()
    stored = {**TRAINED_MODEL, "input_norm": "${oc.env:CAPSLIGHT_TEST_SECRET}"}
    changed = adopt_checkpoint_model(cfg, {"hyper_parameters": {"cfg": {"model": stored}}}, "x.ckpt")
    assert "model.input_norm: 'imagenet' -> '${oc.env:CAPSLIGHT_TEST_SECRET}'" in changed
    assert cfg.model.input_norm == "${oc.env:CAPSLIGHT_TEST_SECRET}"
    typed = {**TRAINED_MODEL, "coarse_stride": "${oc.env:CAPSLIGHT_TEST_STRIDE}"}
    monkeypatch.setenv("CAPSLIGHT_TEST_STRIDE", "8")
    with pytest.raises(InitFromError, match=r"x.ckpt: its model config does not fit .*coarse_stride"):
        adopt_checkpoint_model(_run_cfg(), {"hyper_parameters": {"cfg": {"model": typed}}}, "x.ckpt")


def test_init_model_from_run_keeps_the_runs_value_and_refuses_a_key_it_does_not_know():
    cfg = _run_cfg(init_model_from_run=["model.input_norm", "model.matching"])
    changed = adopt_checkpoint_model(cfg, {"hyper_parameters": {"cfg": {"model": TRAINED_MODEL}}}, "x.ckpt")
    assert changed == ["model.coarse_stride: 16 -> 8", "model.descriptor_coarse_weight: 1.0 -> 0.75"]
    assert cfg.model.input_norm == "imagenet" and cfg.model.matching.window_frac == 0.125
    for bad in ("input_norm", "model.input_nrom", "data.image_size"):
        with pytest.raises(InitFromError, match=f"init_model_from_run: '{bad}' is not a key of the model"):
            adopt_checkpoint_model(_run_cfg(init_model_from_run=[bad]), {}, "x.ckpt")
    future = {"hyper_parameters": {"cfg": {"model": {**TRAINED_MODEL, "warp_drive": True}}}}
    with pytest.raises(InitFromError, match=r"future.ckpt: its model config does not fit .*warp_drive"):
        adopt_checkpoint_model(_run_cfg(), future, "future.ckpt")


def test_init_from_loads_exactly_the_weights(tmp_path):
    torch.manual_seed(1)
    src = _net()
    _lightning_ckpt(tmp_path / "a.ckpt", src)
    torch.manual_seed(2)
    dst = _net()
    assert any(not torch.equal(a, b) for a, b in zip(src.state_dict().values(), dst.state_dict().values()))
    info = load_init_weights(dst, tmp_path / "a.ckpt")
    assert info["tensors"] == len(src.state_dict())
    for k, v in src.state_dict().items():
        assert torch.equal(v, dst.state_dict()[k]), k
    torch.save(src.state_dict(), tmp_path / "bare.pt")  # a bare state dict of the network works too
    load_init_weights(_net(), tmp_path / "bare.pt")


def test_init_from_refuses_missing_bad_and_mismatching_checkpoints(tmp_path):
    net = _net()
    with pytest.raises(InitFromError, match="nope.ckpt: no such checkpoint file"):
        load_init_weights(net, tmp_path / "nope.ckpt")
    (tmp_path / "junk.ckpt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(InitFromError, match="junk.ckpt: cannot be read as a weights-only checkpoint"):
        load_init_weights(net, tmp_path / "junk.ckpt")
    torch.save({"state_dict": {"net.x": 3}}, tmp_path / "odd.ckpt")  # weights-only loadable, but no tensors
    with pytest.raises(InitFromError, match="odd.ckpt: not a checkpoint"):
        load_init_weights(net, tmp_path / "odd.ckpt")
    _lightning_ckpt(tmp_path / "other.ckpt", _net(coarse_dim=64), coarse_dim=64)
    before = {k: v.clone() for k, v in net.state_dict().items()}
    with pytest.raises(InitFromError, match="other.ckpt: the checkpoint does not fit") as e:
        load_init_weights(net, tmp_path / "other.ckpt")
    assert "shape mismatch" in str(e.value) and "coarse_dim=64" in str(e.value)
    assert all(torch.equal(v, net.state_dict()[k]) for k, v in before.items())  # nothing half-loaded
    sd = _net().state_dict()
    sd.pop(next(iter(sd)))
    torch.save(sd, tmp_path / "short.pt")
    with pytest.raises(InitFromError, match="1 missing"):
        load_init_weights(net, tmp_path / "short.pt")


def test_finetune_on_the_photos_from_a_checkpoint(photos_out, tmp_path):
    """The loop end to end: experiment=finetune init_from=<checkpoint> data.root=<photos out> trains a step from
    exactly the checkpoint's weights with a fresh optimizer, as the checkpoint's network (its stride-8 coarse level
    and instance-normalised input, where experiment=finetune's schema defaults are 16 and imagenet)."""
    from hydra import compose, initialize_config_dir

    from capslight.config import register_configs
    from capslight.training.train import train
    from tests.conftest import CONF_DIR

    register_configs()
    torch.manual_seed(3)
    src = _net()
    _lightning_ckpt(tmp_path / "base.ckpt", src, coarse_stride=8, input_norm="instance")
    tiny = ["data.image_size=[96,128]", "data.num_queries=32", "data.batch_size=2", "model.channels_last=false",
            "trainer.enable_progress_bar=false", "logger=csv", "trainer.max_steps=1", "trainer.val_check_interval=1",
            "trainer.limit_val_batches=1", "optim.lr=1e-12"]  # so small that one Adam step leaves the weights
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="train", overrides=["experiment=finetune", f"init_from={tmp_path / 'base.ckpt'}",
                                                      f"data.root={photos_out}", f"paths.output_dir={tmp_path / 'run'}",
                                                      *tiny])
    assert cfg.supervision.name == "pose" and cfg.evaluation.enabled is False
    res = train(cfg)
    assert res["global_step"] == 1  # a fresh step counter, not the checkpoint's 123
    assert res["config"]["model"]["coarse_stride"] == 8 and res["config"]["model"]["input_norm"] == "instance"
    ck = torch.load(tmp_path / "run" / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)
    saved = ck["hyper_parameters"]["cfg"]["model"]  # what capslight-eval rebuilds the network from
    assert (saved["coarse_stride"], saved["input_norm"]) == (8, "instance")
    (adam,) = ck["optimizer_states"]
    assert all(int(s["step"]) == 1 for s in adam["state"].values())  # a fresh optimizer
    params = dict(src.named_parameters())
    for k, v in ck["state_dict"].items():
        if k.startswith("net.") and k[4:] in params:
            assert torch.allclose(v, params[k[4:]], atol=1e-6), k


def test_experiment_real_starts_from_a_weights_file_on_the_photos(photos_out, tmp_path):
    """experiment=real end to end on a photos output: init_from a capslight weights file (the shipped file's
    format; init_from=pretrained names the shipped one) trains from exactly its float16 weights, as its network."""
    from hydra import compose, initialize_config_dir

    from capslight.config import register_configs
    from capslight.pretrained import export_weights
    from capslight.training.train import train
    from tests.conftest import CONF_DIR

    register_configs()
    torch.manual_seed(4)
    src = _net()
    _lightning_ckpt(tmp_path / "base.ckpt", src, coarse_stride=8, input_norm="instance")
    weights = export_weights(tmp_path / "base.ckpt", tmp_path / "w.pt")
    tiny = ["data.image_size=[96,128]", "data.num_queries=32", "data.batch_size=2", "model.channels_last=false",
            "trainer.enable_progress_bar=false", "logger=csv", "trainer.max_steps=1", "trainer.val_check_interval=1",
            "trainer.limit_val_batches=1", "optim.lr=1e-12", "optim.ema_decay=null", "data.extra_train_shards=[]",
            "evaluation.enabled=false", "evaluation.curve_every_n_steps=0"]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        default = compose(config_name="train", overrides=["experiment=real"])
        cfg = compose(config_name="train", overrides=["experiment=real", f"init_from={weights}",
                                                      f"data.root={photos_out}", f"paths.output_dir={tmp_path / 'run'}",
                                                      *tiny])
    assert default.init_from == "pretrained" and default.supervision.name == "pose"
    assert list(default.data.extra_train_shards) == ["data/synth/train/*.h5", "data/synth_rotzoom/train/*.h5"]
    res = train(cfg)
    assert res["global_step"] == 1
    assert res["config"]["model"]["coarse_stride"] == 8 and res["config"]["model"]["input_norm"] == "instance"
    ck = torch.load(tmp_path / "run" / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)
    params = dict(src.named_parameters())
    for k, v in ck["state_dict"].items():
        if k.startswith("net.") and k[4:] in params:
            # the file's float16 values (up to the 1e-12 step), not the checkpoint's float32 ones
            torch.testing.assert_close(v, params[k[4:]].detach().half().float(), rtol=0, atol=1e-8, msg=k)
