"""CAPSNet: shapes, any image size, weights, channels_last, the contract's keys, and a constructed c2f match."""

from __future__ import annotations

import math
import urllib.error

import pytest
import torch
import torch.nn.functional as F
import torchvision
from omegaconf import OmegaConf
from torch import nn

from capslight.config import ModelConfig
from capslight.geometry import feature_to_image, sample_at_pixels
from capslight.models import CAPSNet

C2F_KEYS = {"xy1_c", "std1_c", "xy0_c_cycle", "std0_c_cycle", "center1_f", "xy1_f", "std1_f", "xy0_f_cycle",
            "std0_f_cycle", "feats0", "feats1"}
FINE_KEYS = {"xy1_f", "std1_f", "xy0_f_cycle", "std0_f_cycle", "feats0", "feats1"}


def _net(**kw) -> CAPSNet:
    kw.setdefault("coarse_dim", 16)
    kw.setdefault("fine_dim", 8)
    return CAPSNet(**kw)


def _queries(b, n, h, w, gen=None):
    return torch.rand(b, n, 2, generator=gen) * torch.tensor([w - 1.0, h - 1.0])


def test_features_shapes_and_unit_norm():
    net = _net().eval()
    f = net.features(torch.randn(2, 3, 64, 96))
    assert f["coarse"].shape == (2, 16, 4, 6) and f["fine"].shape == (2, 8, 16, 24)
    for v in f.values():
        assert v.dtype == torch.float32
        torch.testing.assert_close(v.norm(dim=1), torch.ones_like(v[:, 0]))


def test_any_image_size_equals_padding_then_cropping():
    net = _net().eval()
    img = torch.randn(1, 3, 50, 70)
    f = net.features(img)
    assert f["coarse"].shape[-2:] == (4, 5) and f["fine"].shape[-2:] == (13, 18)  # ceil(H/s), ceil(W/s)
    padded = net.features(F.pad(img, (0, 80 - 70, 0, 64 - 50)))
    torch.testing.assert_close(f["coarse"], padded["coarse"])
    torch.testing.assert_close(f["fine"], padded["fine"][..., :13, :18])
    out = net(img, torch.randn(1, 3, 50, 70), _queries(1, 10, 50, 70))
    assert out["xy1_f"].shape == (1, 10, 2) and torch.isfinite(out["xy1_f"]).all()


def test_image_smaller_than_stride_raises():
    net = _net()
    with pytest.raises(ValueError, match="image"):
        net.features(torch.randn(1, 3, 12, 64))
    with pytest.raises(ValueError, match="image1"):
        net(torch.randn(1, 3, 32, 32), torch.randn(1, 3, 32, 8), torch.zeros(1, 1, 2))


def test_bad_forward_inputs_name_the_argument():
    net = _net()
    im = torch.randn(2, 3, 32, 48)
    with pytest.raises(ValueError, match="query0"):
        net(im, im, torch.tensor([[[48.0, 3.0]], [[1.0, 1.0]]]))
    with pytest.raises(ValueError, match="batch sizes"):
        net(im, im[:1], torch.zeros(2, 1, 2))
    with pytest.raises(ValueError, match="image0"):
        net(im[:, :1], im, torch.zeros(2, 1, 2))
    with pytest.raises(ValueError, match="query0"):
        net(im, im, torch.zeros(2, 5))


def test_forward_keys_follow_the_contract_and_gradients_reach_both_heads():
    net = _net()
    out = net(torch.randn(2, 3, 64, 96), torch.randn(2, 3, 64, 96), _queries(2, 30, 64, 96))
    assert set(out) == C2F_KEYS
    for k in C2F_KEYS - {"feats0", "feats1"}:
        assert out[k].shape == ((2, 30, 2) if k.startswith(("xy", "center")) else (2, 30)), k
        assert torch.isfinite(out[k]).all()
    assert not out["center1_f"].requires_grad
    (out["xy1_c"].sum() + out["xy1_f"].sum()).backward()
    assert net.net.coarse_head.weight.grad.abs().sum() > 0
    assert net.net.fine_head.weight.grad.abs().sum() > 0
    assert net.net.layer1[0].conv1.weight.grad.abs().sum() > 0


def test_no_c2f_has_no_coarse_level():
    net = _net(coarse_to_fine=False)
    assert net.net.coarse_head is None and net.descriptor_dim == 8
    out = net(torch.randn(1, 3, 64, 96), torch.randn(1, 3, 64, 96), _queries(1, 12, 64, 96))
    assert set(out) == FINE_KEYS and set(out["feats0"]) == {"fine"}
    m = net.match(torch.randn(1, 3, 64, 96), torch.randn(1, 3, 64, 96), _queries(1, 12, 64, 96))
    assert m["xy1"].shape == (1, 12, 2) and "xy1_c" not in m


def test_describe_is_unit_norm_concatenation_of_the_levels():
    net = _net().eval()
    f = net.features(torch.randn(2, 3, 64, 96))
    # coarse cell centres: the coarse half is exactly the map value there
    ij = torch.tensor([[[0, 0], [5, 3], [2, 1]]]).expand(2, 3, 2)
    xy = feature_to_image(ij.float(), 16)
    d = net.describe(f, xy, (64, 96))
    assert d.shape == (2, 3, 24)
    torch.testing.assert_close(d.norm(dim=-1), torch.ones(2, 3))
    want_c = torch.stack([f["coarse"][b, :, ij[b, :, 1], ij[b, :, 0]].T for b in range(2)])
    torch.testing.assert_close(d[..., :16] * math.sqrt(2), want_c)
    want_f = F.normalize(sample_at_pixels(f["fine"], xy, (64, 96)), dim=-1)
    torch.testing.assert_close(d[..., 16:] * math.sqrt(2), want_f)
    with pytest.raises(ValueError, match="xy"):
        net.describe(f, torch.tensor([[[96.0, 0.0]]]).expand(2, 1, 2), (64, 96))


def test_describe_levels_pick_one_unit_level():
    net = _net().eval()
    f = net.features(torch.randn(2, 3, 64, 96))
    xy = torch.tensor([[[3.0, 7.5], [40.25, 20.0]]]).expand(2, 2, 2)
    both = net.describe(f, xy, (64, 96))
    coarse = net.describe(f, xy, (64, 96), levels=("coarse",))
    fine = net.describe(f, xy, (64, 96), levels=["fine"])
    assert coarse.shape == (2, 2, 16) and fine.shape == (2, 2, 8)
    torch.testing.assert_close(coarse.norm(dim=-1), torch.ones(2, 2))
    # the concatenation is exactly the two unit levels over sqrt(2), in the order coarse, fine
    torch.testing.assert_close(both, torch.cat([coarse, fine], -1) / math.sqrt(2))
    torch.testing.assert_close(net.describe(f, xy, (64, 96), levels=("fine", "coarse")), both)
    for bad in ((), ("middle",)):
        with pytest.raises(ValueError, match="levels="):
            net.describe(f, xy, (64, 96), levels=bad)
    with pytest.raises(ValueError, match="no \\['coarse'\\]"):
        net.describe({"fine": f["fine"]}, xy, (64, 96), levels=("coarse",))


def test_channels_last_gives_the_same_maps():
    torch.manual_seed(0)
    a = _net(channels_last=False).eval()
    b = _net(channels_last=True).eval()
    b.load_state_dict(a.state_dict())
    assert b.net.layer1[0].conv1.weight.is_contiguous(memory_format=torch.channels_last)
    img = torch.randn(1, 3, 64, 96)
    fa, fb = a.features(img), b.features(img)
    for k in fa:
        torch.testing.assert_close(fa[k], fb[k], rtol=1e-4, atol=1e-5)


def test_local_weights_file_is_loaded(tmp_path):
    torch.manual_seed(1)
    ref = torchvision.models.resnet18()
    path = tmp_path / "resnet18.pth"
    torch.save(ref.state_dict(), path)
    net = _net(weights=str(path))
    torch.testing.assert_close(net.net.layer3[1].conv2.weight, ref.layer3[1].conv2.weight)
    torch.testing.assert_close(net.net.stem[1].running_var, ref.bn1.running_var)


def test_bad_weights_raise_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        _net(weights=str(tmp_path / "missing.pth"))
    state = torchvision.models.resnet18().state_dict()
    state["layer2.0.conv1.weight"] = torch.zeros(128, 64, 1, 1)  # e.g. a resnet50-style bottleneck
    torch.save(state, tmp_path / "wrong_shape.pth")
    with pytest.raises(ValueError, match="shape mismatch"):
        _net(weights=str(tmp_path / "wrong_shape.pth"))
    del state["layer3.1.bn2.running_mean"]
    torch.save(state, tmp_path / "missing_key.pth")
    with pytest.raises(ValueError, match="missing key"):
        _net(weights=str(tmp_path / "missing_key.pth"))


def test_imagenet_offline_error_says_how_to_pass_a_file(monkeypatch):
    import torchvision.models._api as api

    def offline(*args, **kwargs):
        raise urllib.error.URLError("no network")

    monkeypatch.setattr(api, "load_state_dict_from_url", offline)
    with pytest.raises(RuntimeError, match=r"model\.backbone\.weights=/path/to/resnet18-.*\.pth"):
        _net(weights="imagenet")


def test_from_config_reads_model_config():
    cfg = OmegaConf.structured(ModelConfig)
    cfg.backbone.coarse_dim, cfg.backbone.fine_dim = 24, 12
    cfg.matching.temperature = 0.05
    cfg.matching.window_center = "expectation"
    net = CAPSNet.from_config(cfg)
    assert net.descriptor_dim == 36 and net.matcher.temperature == 0.05
    assert net.window_center == "expectation" and net.net.channels_last == cfg.channels_last
    with pytest.raises(ValueError, match="window_center"):
        CAPSNet.from_config({"matching": {"window_center": "middle"}})


def test_bf16_autocast_forward_is_finite_float32():
    net = _net(channels_last=True)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = net(torch.randn(1, 3, 64, 96), torch.randn(1, 3, 64, 96), _queries(1, 20, 64, 96))
    for k in ("xy1_c", "xy1_f", "std1_f", "xy0_f_cycle"):
        assert out[k].dtype == torch.float32 and torch.isfinite(out[k]).all()


class _ShiftedMaps(nn.Module):
    """Stand-in backbone: image 1's maps are image 0's shifted by (dx, dy) fine cells (one coarse cell per 4)."""

    def __init__(self, fine0, coarse0, dx, dy):
        super().__init__()
        self.coarse_dim, self.fine_dim = coarse0.shape[1], fine0.shape[1]
        self.maps = {0: {"fine": fine0, "coarse": coarse0},
                     1: {"fine": torch.roll(fine0, (dy, dx), (2, 3)),
                         "coarse": torch.roll(coarse0, (dy // 4, dx // 4), (2, 3))}}

    def forward(self, image):
        which = image[:, 0, 0, 0].long().tolist()  # the test's images are constant 0 or 1
        return {k: torch.cat([self.maps[i][k] for i in which]) for k in ("fine", "coarse")}


def test_coarse_to_fine_finds_a_constructed_match():
    gen = torch.Generator().manual_seed(7)
    H, W, dx, dy = 128, 192, 8, 4  # shift of (32, 16) px: two coarse cells right, one down
    fine0 = F.normalize(torch.randn(1, 64, H // 4, W // 4, generator=gen), dim=1)
    coarse0 = F.normalize(torch.randn(1, 128, H // 16, W // 16, generator=gen), dim=1)
    net = _net(temperature=0.01)
    net.net = _ShiftedMaps(fine0, coarse0, dx, dy)
    # Queries at fine cell centres (-6, +2) px off the centre of coarse cell (j, i), so their (bilinear) coarse
    # descriptor is closest to cell (j, i); the match is 2 cells right and 1 down, on the window's left edge.
    j, i = torch.meshgrid(torch.arange(W // 16 - 2), torch.arange(H // 16 - 1), indexing="xy")
    q = torch.stack([16.0 * j + 1.5, 16.0 * i + 9.5], -1).reshape(1, -1, 2)
    truth = q + torch.tensor([4.0 * dx, 4.0 * dy])
    im0, im1 = torch.zeros(1, 3, H, W), torch.ones(1, 3, H, W)
    m = net.match(im0, im1, q)
    torch.testing.assert_close(m["xy1"], truth)
    torch.testing.assert_close(m["xy1_c"], torch.floor(truth / 16) * 16 + 7.5)
    out = net(im0, im1, q)
    torch.testing.assert_close(out["xy1_f"], truth, atol=0.05, rtol=0)
    torch.testing.assert_close(out["xy0_f_cycle"], q, atol=0.05, rtol=0)
    assert (out["std1_f"] < 0.5).all()
