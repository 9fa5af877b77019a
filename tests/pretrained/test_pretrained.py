"""The shipped weights (capslight/pretrained): the file format round trip, its named errors, and the file itself
matching a real pair of ../shared/data above a stated floor."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from capslight.features.caps import CAPS
from capslight.models.caps_net import CAPSNet
from capslight.pretrained import (
    DEFAULT_WEIGHTS,
    PretrainedWeightsError,
    blend_states,
    export_weights,
    load_pretrained,
    read_weights,
    state_digest,
)

MODEL_CFG = {"backbone": {"name": "resnet18", "weights": None, "coarse_dim": 32, "fine_dim": 32},
             "matching": {"similarity": "correlation", "temperature": 0.1, "window_frac": 0.125,
                          "window_center": "argmax"}, "coarse_to_fine": True, "channels_last": False,
             "descriptor_coarse_weight": 0.75}


@pytest.fixture(scope="module")
def trained_ckpt(tmp_path_factory):
    """A training checkpoint's layout (``net.*`` the model, ``train_net.*`` beside it, an optimizer state)."""
    torch.manual_seed(0)
    net = CAPSNet.from_config(MODEL_CFG)
    path = tmp_path_factory.mktemp("ckpt") / "last.ckpt"
    sd = {f"net.{k}": v for k, v in net.state_dict().items()}
    sd.update({f"train_net.{k}": torch.zeros_like(v) for k, v in net.state_dict().items()})
    torch.save({"state_dict": sd, "optimizer_states": [{"state": {}}], "global_step": 7,
                "hyper_parameters": {"cfg": {"model": MODEL_CFG, "optim": {"lr": 1e-4}}}}, path)
    return path, net.eval()


def _image(seed=0, hw=(96, 128)):
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.integers(0, 256, (*hw, 3), dtype=np.uint8), (0, 0), 2.0)
    return cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX)


def test_export_keeps_the_model_in_float16_and_loads_back_in_float32(trained_ckpt, tmp_path):
    ckpt, net = trained_ckpt
    out = export_weights(ckpt, tmp_path / "w.pt", {"recipe": "test", "steps": 7})
    doc = read_weights(out)
    assert doc["format"] == "capslight-weights" and doc["provenance"] == {"recipe": "test", "steps": 7}
    assert not any(k.startswith("train_net") for k in doc["state_dict"])  # the model only, not the trained copy
    floats = [v for v in doc["state_dict"].values() if v.is_floating_point()]
    assert floats and all(v.dtype == torch.float16 for v in floats)
    assert doc["state_dict"]["net.stem.1.num_batches_tracked"].dtype == torch.int64
    loaded, cfg, prov = load_pretrained(out)
    assert cfg["descriptor_coarse_weight"] == 0.75 and prov["steps"] == 7
    assert all(p.dtype == torch.float32 for p in loaded.parameters())
    for (k, a), b in zip(loaded.state_dict().items(), net.state_dict().values()):
        if a.is_floating_point():  # float16 rounding: relative 2^-11, up to the smallest subnormal
            torch.testing.assert_close(a, b.to(torch.float16).float(), rtol=0, atol=0, msg=k)
    kp = np.array([[5, 7], [60.5, 40.25], [120, 90]], np.float32)
    im = _image()
    d_ckpt = CAPS(net, device="cpu").extract(im, keypoints=kp)["descriptors"]
    d_file = CAPS.from_checkpoint(out, device="cpu").extract(im, keypoints=kp)["descriptors"]
    assert np.abs(d_file - d_ckpt).max() < 5e-3  # unit descriptors: float16 weights move them a little


@pytest.mark.parametrize("case", ["missing", "truncated", "flipped", "training_ckpt", "version"])
def test_a_bad_weights_file_is_named(trained_ckpt, tmp_path, case):
    ckpt, _ = trained_ckpt
    path = export_weights(ckpt, tmp_path / "w.pt")
    expect = {"missing": "not found", "truncated": "cannot read", "flipped": "corrupt weights",
              "training_ckpt": "not a capslight weights file", "version": "version 99"}[case]
    if case == "missing":
        path = tmp_path / "absent.pt"
    elif case == "truncated":
        path.write_bytes(path.read_bytes()[:1000])
    elif case == "flipped":  # one value changed, the recorded digest kept
        doc = torch.load(path, weights_only=True)
        doc["state_dict"]["net.stem.0.weight"].view(-1)[0] += 1
        torch.save(doc, path)
    elif case == "training_ckpt":
        path = ckpt
    else:
        doc = torch.load(path, weights_only=True)
        torch.save({**doc, "version": 99}, path)
    with pytest.raises(PretrainedWeightsError, match=expect) as e:
        read_weights(path)
    assert str(path) in str(e.value)


def test_digest_sees_names_dtypes_shapes_and_bytes():
    a = {"x": torch.zeros(4, dtype=torch.float16)}
    assert state_digest(a) == state_digest({"x": torch.zeros(4, dtype=torch.float16)})
    for other in ({"y": torch.zeros(4, dtype=torch.float16)}, {"x": torch.zeros(4, dtype=torch.float32)},
                  {"x": torch.zeros(2, 2, dtype=torch.float16)}, {"x": torch.tensor([0, 0, 0, 1.0]).half()}):
        assert state_digest(other) != state_digest(a)


def test_the_cli_writes_a_checked_file(trained_ckpt, tmp_path, capsys):
    from capslight.pretrained import main

    ckpt, _ = trained_ckpt
    assert main([f"ckpt={ckpt}", f"out={tmp_path / 'w.pt'}"]) == 0
    assert "wrote" in capsys.readouterr().out and read_weights(tmp_path / "w.pt")
    assert main([f"ckpt={tmp_path / 'nope.ckpt'}", f"out={tmp_path / 'x.pt'}"]) == 1
    assert "nope.ckpt" in capsys.readouterr().err and not (tmp_path / "x.pt").exists()
    assert main(["chkpt=x"]) == 2


def test_blend_is_the_convex_combination_of_the_two_networks():
    ft = {"w": torch.tensor([1.0, 2.0, -4.0]), "h": torch.tensor([2.0], dtype=torch.float16),
          "n": torch.tensor(7)}
    base = {"w": torch.tensor([3.0, 2.0, 0.0]), "h": torch.tensor([4.0], dtype=torch.float16),
            "n": torch.tensor(3)}
    out = blend_states(ft, base, 0.25)
    torch.testing.assert_close(out["w"], torch.tensor([2.5, 2.0, -1.0]), rtol=0, atol=0)
    assert out["h"].dtype == torch.float16 and out["h"].item() == 3.5  # the fine-tuned tensor's dtype
    assert out["n"].item() == 7  # a counter is the fine-tuned network's, not averaged
    for alpha, want in ((1.0, ft), (0.0, base)):
        assert torch.equal(blend_states(ft, base, alpha)["w"], want["w"])


@pytest.mark.parametrize("case", ["alpha", "names", "shape"])
def test_blend_names_what_does_not_fit(case):
    ft = {"a.weight": torch.zeros(3), "b.weight": torch.zeros(2)}
    base = {"a.weight": torch.zeros(3), "b.weight": torch.zeros(2)}
    alpha, expect = 0.5, ""
    if case == "alpha":
        alpha, expect = 1.5, "alpha must be in"
    elif case == "names":
        base = {"a.weight": torch.zeros(3), "c.weight": torch.zeros(2)}
        expect = "b.weight, c.weight"
    else:
        base = {"a.weight": torch.zeros(4), "b.weight": torch.zeros(2)}
        expect = "a.weight: \\(3,\\)"
    with pytest.raises(ValueError, match=expect):
        blend_states(ft, base, alpha)


def test_export_blends_with_a_base_file_and_records_it(trained_ckpt, tmp_path, capsys):
    ckpt, net = trained_ckpt
    torch.manual_seed(1)
    other = CAPSNet.from_config(MODEL_CFG)
    other_ckpt = tmp_path / "base.ckpt"
    torch.save({"state_dict": {f"net.{k}": v for k, v in other.state_dict().items()},
                "hyper_parameters": {"cfg": {"model": MODEL_CFG}}}, other_ckpt)
    base_file = export_weights(other_ckpt, tmp_path / "base.pt")
    out = export_weights(ckpt, tmp_path / "blend.pt", {"recipe": "test"}, blend_with=base_file, blend_alpha=0.5)
    doc = read_weights(out)
    assert doc["provenance"]["blend"] == {"base": str(base_file), "alpha": 0.5,
                                          "base_sha256": read_weights(base_file)["sha256"]}
    k = "net.stem.0.weight"
    want = (0.5 * net.state_dict()[k] + 0.5 * read_weights(base_file)["state_dict"][k].float()).half()
    torch.testing.assert_close(doc["state_dict"][k], want, rtol=0, atol=0)
    # the CLI: blend_with= a file; a base of another network is named
    from capslight.pretrained import main

    assert main([f"ckpt={ckpt}", f"out={tmp_path / 'c.pt'}", f"blend_with={base_file}", "blend_alpha=0.5"]) == 0
    assert torch.equal(read_weights(tmp_path / "c.pt")["state_dict"][k], want)
    capsys.readouterr()
    assert main([f"ckpt={ckpt}", f"out={tmp_path / 'd.pt'}", "blend_with=shipped"]) == 1  # 32-d against 128-d
    err = capsys.readouterr().err
    assert f"cannot blend {ckpt} with {DEFAULT_WEIGHTS}" in err and "coarse_head.weight" in err
    assert not (tmp_path / "d.pt").exists()


def test_blend_with_init_finds_what_the_run_started_from(trained_ckpt, tmp_path, capsys):
    from capslight.pretrained import main, run_init_weights

    ckpt, _ = trained_ckpt
    assert main([f"ckpt={ckpt}", f"out={tmp_path / 'e.pt'}", "blend_with=init"]) == 1  # started from scratch
    assert "did not start from weights" in capsys.readouterr().err and not (tmp_path / "e.pt").exists()
    doc = torch.load(ckpt, weights_only=True)
    for init, want in (("pretrained", DEFAULT_WEIGHTS), (str(tmp_path / "gone.pt"), None)):
        doc["hyper_parameters"]["cfg"]["init_from"] = init
        torch.save(doc, tmp_path / "ft.ckpt")
        if want is None:
            with pytest.raises(ValueError, match="gone.pt"):
                run_init_weights(tmp_path / "ft.ckpt")
        else:
            assert run_init_weights(tmp_path / "ft.ckpt") == want
    base = export_weights(ckpt, tmp_path / "base.pt")
    doc["hyper_parameters"]["cfg"]["init_from"] = str(base)
    torch.save(doc, tmp_path / "ft.ckpt")
    assert main([f"ckpt={tmp_path / 'ft.ckpt'}", f"out={tmp_path / 'f.pt'}", "blend_with=init"]) == 0
    assert read_weights(tmp_path / "f.pt")["provenance"]["blend"]["base"] == str(base)


# -- the shipped file ------------------------------------------------------------------------------------------------
def test_the_shipped_file_is_there_and_says_how_it_was_trained():
    doc = read_weights()  # PretrainedWeightsError if the package lacks it or it is corrupt
    assert DEFAULT_WEIGHTS.stat().st_size < 20 * 2**20
    prov = doc["provenance"]
    for key in ("recipe", "commit", "steps", "cpu", "data"):
        assert prov.get(key), key


# The floor: the shipped weights' mutual-NN matches on HPatches i_leuven 1 -> 2 (illumination, identity geometry in
# the stored images' frame up to the given homography), 640 px, 1024 SIFT keypoints; the share of matches within 3 px
# of the ground truth. Measured with the shipped file (the blend of docs/results/real.md#the-blend): 615 matches,
# 87.2%; with the train-long file it replaced, 604 and 88.7%. The floor sits well below both.
LEUVEN_MMA3_FLOOR = 0.7


@pytest.mark.shared_data
def test_the_shipped_weights_match_a_real_pair(shared_data):
    from capslight.features.caps import match_pair
    from capslight.image import read_image

    seq = shared_data / "homography" / "i_leuven"
    im0, im1 = read_image(seq / "1.ppm"), read_image(seq / "2.ppm")
    H = np.loadtxt(seq / "H_1_2")
    caps = CAPS(device="cpu", resize=640)
    f0 = caps.extract(im0, keypoints="sift", max_keypoints=1024)
    f1 = caps.extract(im1, keypoints="sift", max_keypoints=1024)
    m = match_pair(f0, f1)
    assert len(m["matches"]) >= 300
    proj = cv2.perspectiveTransform(m["mkpts0"].reshape(-1, 1, 2).astype(np.float64), H).reshape(-1, 2)
    mma3 = float(np.mean(np.linalg.norm(proj - m["mkpts1"], axis=1) <= 3))
    assert mma3 >= LEUVEN_MMA3_FLOOR, mma3


def test_extract_and_eval_use_the_shipped_weights_without_a_checkpoint(tmp_path):
    """`capslight-extract method=caps` with no ckpt= describes with the shipped network."""
    import h5py

    from capslight.features.export import main

    folder = tmp_path / "imgs"
    folder.mkdir()
    for k in range(2):
        cv2.imwrite(str(folder / f"{k}.png"), _image(k, (120, 160)))
    main([f"images={folder}", f"output={tmp_path / 'f.h5'}", "method=caps", "max_keypoints=64"])
    with h5py.File(tmp_path / "f.h5") as f:
        kp, desc = f["0.png/keypoints"][()], f["0.png/descriptors"][()]
    want = CAPS(device="cpu").extract(cv2.cvtColor(_image(0, (120, 160)), cv2.COLOR_BGR2RGB), keypoints=kp)
    d = desc.T if desc.shape[0] != len(kp) else desc  # hloc stores (D, N)
    np.testing.assert_allclose(d, want["descriptors"], atol=1e-3)
