"""SuperPoint keypoints from a local weights file: depth-to-space, NMS/border/top-k, loading, SuperPoint + CAPS."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from capslight import CAPS
from capslight.features.methods import build_method
from capslight.image import to_gray
from capslight.keypoints import detect_keypoints
from capslight.keypoints.superpoint import (
    SuperPointNet,
    heatmap_keypoints,
    load_superpoint,
    logits_to_heatmap,
    superpoint_keypoints,
)
from capslight.models.caps_net import CAPSNet
from tests.features.test_caps import MODEL_CFG
from tests.helpers.hpatches_layout import noise_texture


@pytest.fixture(scope="module")
def sp_file(tmp_path_factory):
    """A real state-dict file of a randomly initialised SuperPointNet (and the net itself)."""
    torch.manual_seed(0)
    net = SuperPointNet().eval()
    path = tmp_path_factory.mktemp("sp") / "superpoint_v1.pth"
    torch.save(net.state_dict(), path)
    return path, net


def _assert_nms_border(xy: np.ndarray, hw: tuple[int, int], radius: int, border: int):
    h, w = hw
    assert (xy[:, 0] >= border).all() and (xy[:, 0] < w - border).all()
    assert (xy[:, 1] >= border).all() and (xy[:, 1] < h - border).all()
    cheb = np.abs(xy[:, None] - xy[None]).max(-1)
    np.fill_diagonal(cheb, np.inf)
    assert (cheb > radius).all(), "two keypoints within the NMS radius"


def test_depth_to_space_one_hot_cells():
    hc, wc = 3, 4
    for r, c in [(0, 0), (1, 2), (2, 3)]:
        for k in range(64):
            logits = torch.zeros(1, 65, hc, wc)
            logits[0, k, r, c] = 10.0
            heat = logits_to_heatmap(logits)[0]
            assert heat.shape == (8 * hc, 8 * wc)
            i, j = divmod(int(heat.argmax()), 8 * wc)
            assert (i, j) == (8 * r + k // 8, 8 * c + k % 8)
            peak = np.exp(10.0) / (np.exp(10.0) + 64)  # softmax over 65 channels, one of them at 10
            assert heat[i, j].item() == pytest.approx(peak, rel=1e-5)
    # the dustbin takes probability mass but occupies no pixel: a dominant dustbin empties its cell
    logits = torch.zeros(1, 65, hc, wc)
    logits[0, 64] = 10.0
    heat = logits_to_heatmap(logits)[0]
    assert heat.max().item() == pytest.approx(1 / (np.exp(10.0) + 64), rel=1e-5)
    with pytest.raises(ValueError, match="65"):
        logits_to_heatmap(torch.zeros(1, 64, 2, 2))


def test_heatmap_keypoints_isolated_peaks_and_plateaus():
    heat = torch.full((40, 50), 0.001)
    peaks = {(10, 12): 0.9, (30, 40): 0.5, (20, 25): 0.7, (2, 20): 0.95, (15, 48): 0.8}  # (y, x); two in border
    for (y, x), v in peaks.items():
        heat[y, x] = v
    xy, s = heatmap_keypoints(heat, threshold=0.005, nms_radius=4, border=4)
    assert xy.dtype == np.float32 and s.dtype == np.float32
    np.testing.assert_array_equal(xy, [[12, 10], [25, 20], [40, 30]])  # x, y, by score; border peaks removed
    np.testing.assert_allclose(s, [0.9, 0.7, 0.5])
    xy1, _ = heatmap_keypoints(heat, max_keypoints=1)
    np.testing.assert_array_equal(xy1, [[12, 10]])
    assert len(heatmap_keypoints(heat, threshold=0.95)[0]) == 0
    # quantised random map: many exactly equal neighbours (plateaus); NMS must still leave one per window
    g = torch.Generator().manual_seed(1)
    q = (torch.rand(64, 72, generator=g) * 4).floor() / 4 + 0.25
    xy, s = heatmap_keypoints(q, nms_radius=4, border=4, max_keypoints=None)
    assert len(xy) > 10
    _assert_nms_border(xy, (64, 72), 4, 4)
    assert (np.diff(s) <= 0).all()
    np.testing.assert_array_equal(s, q[xy[:, 1].astype(int), xy[:, 0].astype(int)].numpy())


def test_superpoint_keypoints_from_file(sp_file):
    path, net = sp_file
    img = noise_texture(100, 130, 4)  # sides not multiples of 8: padded, heatmap cropped back
    xy, s = superpoint_keypoints(img, path, max_keypoints=60, device="cpu")
    assert xy.shape == (60, 2) and s.shape == (60,) and xy.dtype == np.float32 and s.dtype == np.float32
    assert (np.diff(s) <= 0).all() and (s >= 0.005).all()
    _assert_nms_border(xy, (100, 130), 4, 4)
    # scores are the heatmap of the same network at those pixels (x = column, y = row)
    x = torch.from_numpy(to_gray(img)).float()[None, None] / 255
    x = torch.nn.functional.pad(x, (0, 6, 0, 4))
    with torch.no_grad():
        heat = logits_to_heatmap(net(x)["logits"])[0, :100, :130]
    np.testing.assert_allclose(s, heat[xy[:, 1].astype(int), xy[:, 0].astype(int)].numpy(), rtol=1e-5)
    # the top-60 are the strongest of the unlimited set, and detect_keypoints is the same path
    xy_all, s_all = superpoint_keypoints(img, path, max_keypoints=None, device="cpu")
    assert len(xy_all) > 60
    np.testing.assert_array_equal(xy_all[:60], xy)
    xy_d, s_d = detect_keypoints(img, "superpoint", 60, weights=str(path))
    np.testing.assert_array_equal(xy_d, xy)
    np.testing.assert_array_equal(s_d, s)


def test_bad_weights_files(tmp_path, sp_file):
    img = noise_texture(64, 64, 5)
    with pytest.raises(ValueError, match="needs weights"):
        detect_keypoints(img, "superpoint")
    with pytest.raises(ValueError, match="nope.pth"):
        load_superpoint(tmp_path / "nope.pth")
    (tmp_path / "garbage.pth").write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="garbage.pth"):
        load_superpoint(tmp_path / "garbage.pth")
    state = dict(sp_file[1].state_dict())
    state.pop("convDb.bias")
    torch.save(state, tmp_path / "missing.pth")
    with pytest.raises(ValueError, match=r"missing\.pth.*convDb\.bias"):
        load_superpoint(tmp_path / "missing.pth")
    state = dict(sp_file[1].state_dict())
    state["convPb.weight"] = torch.zeros(64, 256, 1, 1)
    torch.save(state, tmp_path / "shape.pth")
    with pytest.raises(ValueError, match=r"shape\.pth.*convPb\.weight"):
        load_superpoint(tmp_path / "shape.pth")


def test_superpoint_plus_caps_end_to_end(sp_file):
    path, _ = sp_file
    torch.manual_seed(0)
    caps = CAPS(CAPSNet.from_config(MODEL_CFG).eval(), device="cpu", superpoint_weights=str(path))
    img = noise_texture(96, 120, 6)
    f = caps.extract(img, keypoints="superpoint", max_keypoints=40)
    xy, s = superpoint_keypoints(img, path, max_keypoints=40, device="cpu")
    np.testing.assert_array_equal(f["keypoints"], xy)
    np.testing.assert_array_equal(f["scores"], s)
    assert f["descriptors"].shape == (40, 64)
    np.testing.assert_allclose(np.linalg.norm(f["descriptors"], axis=1), 1.0, atol=1e-5)
    # descriptors at SuperPoint keypoints == descriptors at the same points given explicitly
    np.testing.assert_allclose(caps.extract(img, keypoints=xy)["descriptors"], f["descriptors"], atol=1e-6)
    # through build_method (the eval CLI's path); the weights file is part of the cache identity
    m = build_method("caps", caps=caps, detector="superpoint", max_keypoints=40, superpoint_weights=str(path))
    g = m.extract(img)
    np.testing.assert_array_equal(g["keypoints"], xy)
    np.testing.assert_allclose(g["descriptors"], f["descriptors"], atol=1e-6)
    assert str(path.resolve()) in m.config()["superpoint_weights"]
    with pytest.raises(ValueError, match="needs weights"):
        CAPS(caps.net, device="cpu").extract(img, keypoints="superpoint")


def test_eval_config_requires_weights_for_superpoint():
    from omegaconf import OmegaConf

    from capslight.benchmarks.config import EvalConfig, validate
    from capslight.benchmarks.hpatches import HPatchesConfig
    from capslight.features.matcher_registry import MNNMatcherConfig

    cfg = OmegaConf.structured(EvalConfig)
    cfg.benchmark = OmegaConf.structured(HPatchesConfig)
    cfg.benchmark.root = "/tmp"
    cfg.method.name, cfg.ckpt, cfg.method.detector = "caps", "x.ckpt", "superpoint"
    with pytest.raises(ValueError, match=r"(?s)superpoint_weights.*matcher must be set \(matcher=mnn"):
        validate(cfg)  # both named at once (a config built in code has no matcher until one is set)
    cfg.matcher = OmegaConf.structured(MNNMatcherConfig)
    with pytest.raises(ValueError, match="superpoint_weights"):
        validate(cfg)
    cfg.method.superpoint_weights = "sp.pth"
    validate(cfg)
