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
from capslight.descriptor_layout import level_scales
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


def _cells(h, w, s):
    """Pixel centres (h*w, 2) of a stride-s map, row-major, written out: (s j + (s - 1) / 2, s i + (s - 1) / 2)."""
    i, j = torch.meshgrid(torch.arange(h), torch.arange(w), indexing="ij")
    return torch.stack([s * j + (s - 1) / 2, s * i + (s - 1) / 2], -1).reshape(-1, 2).float()


def _dist(d, fmap, coords, t):
    """Softmax of d . fmap / t over the listed cells: (prob (K,), mean (2,), var ())."""
    p = torch.softmax((fmap.flatten(1).T @ d) / t, 0) if fmap.ndim == 3 else torch.softmax(fmap @ d / t, 0)
    mean = p @ coords
    return p, mean, (p * (coords - mean).pow(2).sum(-1)).sum()


def _block(fmap, coarse_xy):
    """The 4 x 4 fine cells inside the coarse cell centred on coarse_xy: (descriptors (16, C), centres (16, 2))."""
    j, i = int((coarse_xy[0] - 7.5) // 16), int((coarse_xy[1] - 7.5) // 16)
    cells = fmap[:, 4 * i:4 * i + 4, 4 * j:4 * j + 4]
    ii, jj = torch.meshgrid(torch.arange(4 * i, 4 * i + 4), torch.arange(4 * j, 4 * j + 4), indexing="ij")
    return cells.flatten(1).T, torch.stack([4 * jj + 1.5, 4 * ii + 1.5], -1).reshape(-1, 2).float()


def _by_hand(out, q, t, normalize=True, cycle="capslight"):
    """Every output of forward for window_frac = 1/4 on a 64 x 96 image (fine window = the 4 x 4 fine cells of
    the coarse peak's cell), recomputed from the returned maps with plain softmax sums."""
    nrm = (lambda v: F.normalize(v, dim=-1)) if normalize else (lambda v: v)
    want = {k: torch.zeros(q.shape[:2] + ((2,) if k.startswith(("xy", "center")) else ())) for k in C2F_KEYS
            if not k.startswith("feats")}
    cc = _cells(4, 6, 16)
    for b in range(q.shape[0]):
        f0, f1 = out["feats0"]["fine"][b], out["feats1"]["fine"][b]
        c0, c1 = out["feats0"]["coarse"][b], out["feats1"]["coarse"][b]
        for n in range(q.shape[1]):
            qq = q[b:b + 1, n:n + 1]
            p, xy1_c, var = _dist(nrm(sample_at_pixels(c0[None], qq, (64, 96))[0, 0]), c1, cc, t)
            peak1 = cc[p.argmax()]
            start = xy1_c if cycle == "capslight" else peak1
            pb, xy0_c, var0 = _dist(nrm(sample_at_pixels(c1[None], start.view(1, 1, 2), (64, 96))[0, 0]), c0, cc, t)
            desc, coords = _block(f1, peak1)
            _, xy1_f, var_f = _dist(nrm(sample_at_pixels(f0[None], qq, (64, 96))[0, 0]), desc, coords, t)
            centre0 = cc[pb.argmax()] if cycle == "capslight" else q[b, n]
            desc0, coords0 = _block(f0, centre0)
            _, xy0_f, var0_f = _dist(nrm(sample_at_pixels(f1[None], xy1_f.view(1, 1, 2), (64, 96))[0, 0]), desc0,
                                     coords0, t)
            for k, v in (("xy1_c", xy1_c), ("std1_c", var.sqrt()), ("center1_f", peak1), ("xy0_c_cycle", xy0_c),
                         ("std0_c_cycle", var0.sqrt()), ("xy1_f", xy1_f), ("std1_f", var_f.sqrt()),
                         ("xy0_f_cycle", xy0_f), ("std0_f_cycle", var0_f.sqrt())):
                want[k][b, n] = v
    return want


@pytest.mark.parametrize("normalize,cycle", [(True, "capslight"), (False, "capslight"), (True, "reference"),
                                             (False, "reference")])
def test_forward_values_follow_the_contract(normalize, cycle):
    """Every key's value recomputed by hand from the returned maps (a broad temperature, where the coarse peak and
    the expectation differ, so a swapped window centre or a cycle from the wrong point shows)."""
    torch.manual_seed(0)
    t = 0.5 if normalize else 1.0
    net = _net(temperature=t, window_frac=0.25, normalize=normalize, cycle=cycle).eval()
    gen = torch.Generator().manual_seed(3)
    if cycle == "capslight":
        q = _queries(2, 12, 64, 96, gen)
    else:  # coarse cell centres: the backward fine window centred on the query is then that cell's 4 x 4 block
        q = torch.stack([16.0 * torch.randint(0, 6, (2, 12), generator=gen) + 7.5,
                         16.0 * torch.randint(0, 4, (2, 12), generator=gen) + 7.5], -1)
    with torch.no_grad():
        out = net(torch.randn(2, 3, 64, 96, generator=gen), torch.randn(2, 3, 64, 96, generator=gen), q)
    assert set(out) == C2F_KEYS
    want = _by_hand(out, q, t, normalize, cycle)
    for k, v in want.items():
        torch.testing.assert_close(out[k], v, atol=1e-4, rtol=1e-4, msg=lambda m, k=k: f"{k}: {m}")
    # the window centre is the coarse peak (a cell centre), not the expectation
    assert ((out["center1_f"] - 7.5) % 16 == 0).all() and (out["center1_f"] - out["xy1_c"]).abs().max() > 1


def test_window_center_expectation_places_the_window_at_the_coarse_expectation():
    torch.manual_seed(0)
    net = _net(temperature=0.5, window_center="expectation").eval()
    gen = torch.Generator().manual_seed(4)
    q = _queries(1, 10, 64, 96, gen)
    with torch.no_grad():
        out = net(torch.randn(1, 3, 64, 96, generator=gen), torch.randn(1, 3, 64, 96, generator=gen), q)
    torch.testing.assert_close(out["center1_f"], out["xy1_c"])
    assert ((out["center1_f"] - 7.5) % 16 != 0).any()


def test_gradients_reach_both_heads_and_not_the_window_centre():
    net = _net()
    out = net(torch.randn(2, 3, 64, 96), torch.randn(2, 3, 64, 96), _queries(2, 30, 64, 96))
    assert not out["center1_f"].requires_grad
    (out["xy1_c"].sum() + out["xy1_f"].sum()).backward()
    assert net.net.coarse_head.weight.grad.abs().sum() > 0
    assert net.net.fine_head.weight.grad.abs().sum() > 0
    assert net.net.layer1[0].conv1.weight.grad.abs().sum() > 0


def test_forward_from_features_is_forward_on_precomputed_maps():
    torch.manual_seed(0)
    net = _net().train()
    im0, im1, q = torch.randn(2, 3, 64, 96), torch.randn(2, 3, 64, 96), _queries(2, 9, 64, 96)
    out = net(im0, im1, q)
    f0, f1 = net.pair_features(im0, im1)
    leaves = [{k: v.detach().requires_grad_() for k, v in f.items()} for f in (f0, f1)]
    again = net.forward_from_features(leaves[0], leaves[1], q)
    for k in C2F_KEYS - {"feats0", "feats1"}:
        torch.testing.assert_close(again[k], out[k].detach())
    again["xy1_f"].sum().backward()
    assert leaves[0]["fine"].grad.abs().sum() > 0 and leaves[1]["fine"].grad.abs().sum() > 0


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


def test_describe_coarse_weight_scales_the_levels_before_the_norm():
    """``[w c, f] / sqrt(w^2 + 1)``: analytic value, unit norm, the paper's at w = 1 (to the bit), the net's
    ``descriptor_coarse_weight`` as the default, float64 gradcheck, and a bad weight named."""
    net = _net().eval()
    f = net.features(torch.randn(2, 3, 64, 96))
    xy = torch.tensor([[[3.0, 7.5], [40.25, 20.0], [90.0, 60.0]]]).expand(2, 3, 2)
    coarse = net.describe(f, xy, (64, 96), levels=("coarse",))
    fine = net.describe(f, xy, (64, 96), levels=("fine",))
    paper = net.describe(f, xy, (64, 96))
    assert torch.equal(net.describe(f, xy, (64, 96), coarse_weight=1.0), paper)
    d = net.describe(f, xy, (64, 96), coarse_weight=0.5)
    torch.testing.assert_close(d, torch.cat([0.5 * coarse, fine], -1) / math.sqrt(1.25))
    torch.testing.assert_close(d.norm(dim=-1), torch.ones(2, 3))
    scale = level_scales(0.5)
    torch.testing.assert_close(d[..., :16] / scale["coarse"], coarse)
    torch.testing.assert_close(d[..., 16:] / scale["fine"], fine)
    assert level_scales(1.0) == {"coarse": 1 / math.sqrt(2), "fine": 1 / math.sqrt(2)}
    # the network's own weight is the default; one level alone ignores it
    weighted = _net(descriptor_coarse_weight=0.5).eval()
    weighted.load_state_dict(net.state_dict())
    torch.testing.assert_close(weighted.describe(f, xy, (64, 96)), d)
    torch.testing.assert_close(weighted.describe(f, xy, (64, 96), levels=("fine",)), fine)
    # gradients reach both maps through the weighting (float64)
    maps = {k: v[:1].double().requires_grad_() for k, v in f.items()}
    torch.autograd.gradcheck(lambda c, fi: net.describe({"coarse": c, "fine": fi}, xy[:1].double(), (64, 96),
                                                        coarse_weight=0.3), (maps["coarse"], maps["fine"]))
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="coarse_weight"):
            net.describe(f, xy, (64, 96), coarse_weight=bad)
    with pytest.raises(ValueError, match="model.descriptor_coarse_weight=0"):
        _net(descriptor_coarse_weight=0)


def test_from_config_reads_the_descriptor_coarse_weight():
    cfg = {"backbone": {"name": "resnet18", "weights": None, "coarse_dim": 16, "fine_dim": 8},
           "coarse_stride": 16}
    assert CAPSNet.from_config(cfg).descriptor_coarse_weight == 1.0  # a config without it: the paper's
    assert CAPSNet.from_config({**cfg, "descriptor_coarse_weight": 0.5}).descriptor_coarse_weight == 0.5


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


def test_bf16_autocast_forward_agrees_with_fp32():
    """Float32 outputs under bf16 autocast, close to the fp32 NCHW forward of the same weights (tolerances as in
    tests/training/test_precision.py: the coarse expectation within 2 px, the fine one within 0.5 px where the
    window did not move, the stds within 2%)."""
    torch.manual_seed(0)
    ref = _net(channels_last=False).eval()
    low = _net(channels_last=True).eval()
    low.load_state_dict(ref.state_dict())
    gen = torch.Generator().manual_seed(5)
    im0, im1, q = torch.randn(1, 3, 64, 96, generator=gen), torch.randn(1, 3, 64, 96, generator=gen), \
        _queries(1, 20, 64, 96, gen)
    with torch.no_grad():
        o32 = ref(im0, im1, q)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            o16 = low(im0, im1, q)
    for k in ("xy1_c", "xy1_f", "std1_f", "xy0_f_cycle", "std1_c"):
        assert o16[k].dtype == torch.float32 and torch.isfinite(o16[k]).all(), k
    assert (o16["xy1_c"] - o32["xy1_c"]).abs().max() < 2.0
    torch.testing.assert_close(o16["std1_c"], o32["std1_c"], rtol=0.02, atol=0)
    same = (o16["center1_f"] == o32["center1_f"]).all(-1)
    assert same.float().mean() >= 0.8
    assert (o16["xy1_f"] - o32["xy1_f"])[same].abs().max() < 0.5


class _ShiftedMaps(nn.Module):
    """Stand-in backbone: image 1's maps are image 0's shifted by (dx, dy) fine cells (one coarse cell per
    ``stride / 4``)."""

    def __init__(self, fine0, coarse0, dx, dy, stride=16):
        super().__init__()
        per = stride // 4
        self.coarse_dim, self.fine_dim = coarse0.shape[1], fine0.shape[1]
        self.maps = {0: {"fine": fine0, "coarse": coarse0},
                     1: {"fine": torch.roll(fine0, (dy, dx), (2, 3)),
                         "coarse": torch.roll(coarse0, (dy // per, dx // per), (2, 3))}}

    def forward(self, image):
        which = image[:, 0, 0, 0].long().tolist()  # the test's images are constant 0 or 1
        return {k: torch.cat([self.maps[i][k] for i in which]) for k in ("fine", "coarse")}


def _shifted_problem(t, stride=16):
    """A 192 x 128 pair whose image-1 maps are image 0's shifted by (32, 16) px: at stride 16 two coarse cells
    right, one down (stride 8: four right, two down).

    Queries at fine cell centres (-(s - 1)/2 + 1.5, +2) px off the centre of coarse cell (j, i) (stride 16: (-6, 2),
    stride 8: (-2, 2)), so their (bilinear) coarse descriptor is closest to cell (j, i); the match is on the
    window's left edge. Returns ``(net, fine0, q, truth, im0, im1)``.
    """
    gen = torch.Generator().manual_seed(7)
    H, W, dx, dy = 128, 192, 8, 4
    s, per = stride, stride // 4
    fine0 = F.normalize(torch.randn(1, 64, H // 4, W // 4, generator=gen), dim=1)
    coarse0 = F.normalize(torch.randn(1, 128, H // s, W // s, generator=gen), dim=1)
    net = _net(temperature=t, coarse_stride=stride)
    net.net = _ShiftedMaps(fine0, coarse0, dx, dy, stride)
    j, i = torch.meshgrid(torch.arange(W // s - dx // per), torch.arange(H // s - dy // per), indexing="xy")
    q = torch.stack([s * j + 1.5, s * i + (s - 1) / 2 + 2], -1).reshape(1, -1, 2).float()
    truth = q + torch.tensor([4.0 * dx, 4.0 * dy])
    return net, fine0, q, truth, torch.zeros(1, 3, H, W), torch.ones(1, 3, H, W)


@pytest.mark.parametrize("stride", [16, 8])
def test_coarse_to_fine_finds_a_constructed_match(stride):
    net, _, q, truth, im0, im1 = _shifted_problem(0.01, stride)
    m = net.match(im0, im1, q)
    torch.testing.assert_close(m["xy1"], truth)
    torch.testing.assert_close(m["xy1_c"], torch.floor(truth / stride) * stride + (stride - 1) / 2)
    out = net(im0, im1, q)
    torch.testing.assert_close(out["xy1_f"], truth, atol=0.05, rtol=0)
    torch.testing.assert_close(out["xy0_f_cycle"], q, atol=0.05, rtol=0)
    assert (out["std1_f"] < 0.5).all()


@pytest.mark.parametrize("t", [0.01, 1.0])
def test_test_time_match_is_the_fine_peak_not_the_expectation(t):
    """At T = 1 the window's distribution is broad: the expectation is pulled towards the window centre, the peak
    (what match returns) stays on the true cell, and its score is the peak's probability written out."""
    net, fine0, q, truth, im0, im1 = _shifted_problem(t)
    H, W = im0.shape[-2:]
    m = net.match(im0, im1, q)
    torch.testing.assert_close(m["xy1"], truth)
    # the score: the peak's probability among the window's cells (n = 0.125 * 32 = 4: the 4 x 4 fine cells of the
    # coarse peak's cell), the true cell's correlation being 1
    f1 = net.net.maps[1]["fine"][0]
    for n in range(q.shape[1]):
        d = F.normalize(sample_at_pixels(fine0, q[:, n:n + 1], (H, W))[0, 0], dim=0)
        desc, _ = _block(f1, m["xy1_c"][0, n])
        p = torch.softmax(desc @ d / t, 0)
        torch.testing.assert_close(m["score"][0, n], p.max())
    if t == 1.0:
        out = net(im0, im1, q)
        assert (out["xy1_f"] - truth).abs().max() > 1.0  # the expectation is elsewhere: the test can tell


def test_normalize_false_gives_raw_maps_and_unit_test_time_descriptors():
    torch.manual_seed(0)
    net = _net(normalize=False).eval()
    img = torch.randn(1, 3, 64, 96)
    f = net.features(img)
    raw = net.net(img)
    for k in f:
        torch.testing.assert_close(f[k], raw[k].float())
    assert not torch.allclose(f["fine"].norm(dim=1), torch.ones(1, 16, 24))
    d = net.describe(f, torch.tensor([[[3.0, 7.5]]]), (64, 96))
    torch.testing.assert_close(d.norm(dim=-1), torch.ones(1, 1))


def test_reference_window_is_used_by_forward_and_match():
    from capslight.models.matching_layer import match_window_reference

    torch.manual_seed(0)
    net = _net(window="reference", window_frac=0.25, temperature=0.5).eval()
    gen = torch.Generator().manual_seed(6)
    im0, im1, q = torch.randn(1, 3, 64, 96, generator=gen), torch.randn(1, 3, 64, 96, generator=gen), \
        _queries(1, 8, 64, 96, gen)
    with torch.no_grad():
        out = net(im0, im1, q)
        d0 = F.normalize(sample_at_pixels(out["feats0"]["fine"], q, (64, 96)), dim=-1)
        want = match_window_reference(d0, out["feats1"]["fine"], out["center1_f"], 0.25, 4, 0.5)
        m = net.match(im0, im1, q)
    torch.testing.assert_close(out["xy1_f"], want.xy)
    torch.testing.assert_close(m["xy1"], want.peak_xy)
    off = m["xy1"] - out["center1_f"]  # a sample point of the 4 x 6 grid of +-12 px x +-8 px around the centre
    assert (off[..., 0].abs() <= 12 + 1e-4).all() and (off[..., 1].abs() <= 8 + 1e-4).all()


def test_reference_decoder_structure_and_resolution():
    torch.manual_seed(0)
    net = _net(decoder="reference", normalize=False)
    seen = {}
    for name in ("up3", "fuse2", "up2", "fuse1"):
        getattr(net.net, name).register_forward_hook(lambda m, i, o, name=name: seen.update({name: i[0].shape}))
    img = torch.randn(2, 3, 64, 96)
    f = net.features(img)
    assert f["coarse"].shape == (2, 16, 4, 6) and f["fine"].shape == (2, 8, 16, 24)
    # up-sample first: the 3x3 "up" convolutions run at the higher resolution (stride 8, then 4)
    assert seen["up3"][-2:] == (8, 12) and seen["up2"][-2:] == (16, 24)
    assert seen["fuse2"][1] == 128 + 512 and seen["fuse1"][1] == 64 + 256  # skip + the fixed widths 512 / 256
    for head in (net.net.coarse_head, net.net.fine_head, net.net.up3, net.net.fuse1):
        conv, bn, act = head
        assert conv.bias is not None and isinstance(bn, nn.BatchNorm2d) and isinstance(act, nn.ELU)
    # ELU heads: values > -1, some negative (raw maps with normalize=False)
    assert f["fine"].min() > -1 and (f["fine"] < 0).any()
    light = _net()
    assert isinstance(light.net.fine_head, nn.Conv2d) and light.net.up3[0].bias is None
    assert isinstance(light.net.up3[2], nn.ReLU)
    with pytest.raises(ValueError, match="model.decoder"):
        _net(decoder="heavy")


def test_pair_batchnorm_separate_uses_per_image_statistics():
    torch.manual_seed(0)
    img0, img1 = torch.randn(1, 3, 64, 96), 3 * torch.randn(1, 3, 64, 96) + 1
    for mode in ("joint", "separate"):
        net = _net(pair_batchnorm=mode).train()
        f0, f1 = net.pair_features(img0, img1)
        alone0, alone1 = net.features(img0), net.features(img1)
        both = net.features(torch.cat([img0, img1]))
        for k in f0:
            if mode == "separate":
                torch.testing.assert_close(f0[k], alone0[k])
                torch.testing.assert_close(f1[k], alone1[k])
            else:
                torch.testing.assert_close(f0[k], both[k][:1])
                assert not torch.allclose(f0[k], alone0[k], atol=1e-3)
    with pytest.raises(ValueError, match="model.pair_batchnorm"):
        _net(pair_batchnorm="shared")


def test_full_fine_search_finds_a_match_outside_the_coarse_window():
    """The coarse maps point one coarse cell too far left; the fine maps are right. The window search stays
    near the wrong coarse cell, the full search (the authors' test time) finds the true fine cell."""
    gen = torch.Generator().manual_seed(9)
    H, W, dx, dy = 128, 192, 16, 8  # true shift (64, 32) px
    fine0 = F.normalize(torch.randn(1, 64, H // 4, W // 4, generator=gen), dim=1)
    coarse0 = F.normalize(torch.randn(1, 128, H // 16, W // 16, generator=gen), dim=1)
    nets = {}
    for mode in ("window", "full"):
        net = _net(temperature=0.1, test_fine_search=mode)
        net.net = _ShiftedMaps(fine0, coarse0, dx, dy)
        net.net.maps[1]["coarse"] = torch.roll(coarse0, (dy // 4, dx // 4 - 1), (2, 3))  # one cell short in x
        nets[mode] = net
    q = torch.tensor([[[20.5, 24.5], [41.5, 9.5], [60.0, 40.0]]])
    truth_cell = torch.floor((q + torch.tensor([64.0, 32.0])) / 4) * 4 + 1.5
    im0, im1 = torch.zeros(1, 3, H, W), torch.ones(1, 3, H, W)
    full = nets["full"].match(im0, im1, q)
    win = nets["window"].match(im0, im1, q)
    torch.testing.assert_close(full["xy1"], truth_cell)
    assert ((win["xy1"] - truth_cell).abs().amax(-1) > 8).all()
    torch.testing.assert_close(full["xy1_c"], win["xy1_c"])
    with pytest.raises(ValueError, match="model.test_fine_search"):
        _net(test_fine_search="everywhere")


def test_from_config_reads_the_reference_switches():
    from capslight.config import validate

    cfg = OmegaConf.structured(ModelConfig)
    assert (cfg.matching.normalize, cfg.matching.std_mode, cfg.matching.cycle, cfg.matching.window, cfg.decoder,
            cfg.pair_batchnorm, cfg.test_fine_search) == (True, "total_px", "reference", "grid", "light", "separate",
                                                          "window")  # DEFAULT_IS_REFERENCE: cycle, pair_batchnorm
    cfg.backbone.coarse_dim, cfg.backbone.fine_dim = 8, 8
    cfg.matching.normalize, cfg.matching.temperature = False, 1.0
    cfg.matching.std_mode, cfg.matching.cycle, cfg.matching.window = "reference", "reference", "reference"
    cfg.decoder, cfg.pair_batchnorm, cfg.test_fine_search = "reference", "separate", "full"
    net = CAPSNet.from_config(cfg)
    assert not net.normalize and net.matcher.std_mode == "reference" and net.cycle == "reference"
    assert net.matcher.window_mode == "reference" and net.net.decoder == "reference"
    assert net.pair_batchnorm == "separate" and net.test_fine_search == "full"
    out = net(torch.randn(1, 3, 64, 96), torch.randn(1, 3, 64, 96), _queries(1, 5, 64, 96))
    assert all(torch.isfinite(out[k]).all() for k in C2F_KEYS - {"feats0", "feats1"})
    with pytest.raises(ValueError, match="model.matching.cycle"):
        CAPSNet.from_config({"matching": {"cycle": "loop"}})
    with pytest.raises(ValueError, match="model.matching.std_mode"):
        CAPSNet.from_config({"matching": {"std_mode": "px"}})
    # validate names each bad switch (other errors of the bare schema may come with them)
    from capslight.config import TrainConfig

    tc = OmegaConf.structured(TrainConfig)
    tc.model.matching.cycle, tc.model.decoder, tc.model.test_fine_search = "loop", "heavy", "everywhere"
    tc.model.matching.window, tc.model.matching.window_frac = "reference", 0.02
    with pytest.raises(ValueError) as exc:
        validate(tc)
    for key in ("model.matching.cycle='loop'", "model.decoder='heavy'", "model.test_fine_search='everywhere'",
                "model.matching.window=reference"):
        assert key in str(exc.value), key


# ------------------------------------------------------------------------------------------- coarse stride 8
def test_stride8_shapes_any_size_and_same_weights():
    net8, net16 = _net(coarse_stride=8).eval(), _net().eval()
    f = net8.features(torch.randn(2, 3, 64, 96))
    assert f["coarse"].shape == (2, 16, 8, 12) and f["fine"].shape == (2, 8, 16, 24)
    img = torch.randn(1, 3, 50, 70)
    f = net8.features(img)
    assert f["coarse"].shape[-2:] == (7, 9) and f["fine"].shape[-2:] == (13, 18)  # ceil(H/8), ceil(H/4)
    padded = net8.features(F.pad(img, (0, 72 - 70, 0, 56 - 50)))  # padded to a multiple of 8 only
    torch.testing.assert_close(f["coarse"], padded["coarse"])
    torch.testing.assert_close(f["fine"], padded["fine"][..., :13, :18])
    # ImageNet-compatible: the same parameters (names and shapes) as at stride 16, so weights load as they are
    s8, s16 = net8.state_dict(), net16.state_dict()
    assert {k: v.shape for k, v in s8.items()} == {k: v.shape for k, v in s16.items()}
    net8.load_state_dict(s16)
    out = net8(img, torch.randn(1, 3, 50, 70), _queries(1, 10, 50, 70))
    assert out["xy1_c"].shape == (1, 10, 2) and torch.isfinite(out["xy1_f"]).all()
    with pytest.raises(ValueError, match="coarse_stride"):
        _net(coarse_stride=4)


@pytest.mark.parametrize("decoder", ["light", "reference"])
def test_stride8_from_the_decoder_keeps_layer3_strided_and_any_size(decoder):
    """coarse_source=decoder: a stride-8 coarse map read from the decoder's stride-8 stage, layer3 not dilated."""
    net = _net(coarse_stride=8, coarse_source="decoder", decoder=decoder).eval()
    dilated = _net(coarse_stride=8, decoder=decoder).eval()
    convs = [m for m in net.net.layer3.modules() if isinstance(m, nn.Conv2d)]
    assert all(m.dilation == (1, 1) for m in convs) and any(m.stride == (2, 2) for m in convs)
    assert not any(m.stride == (2, 2) for m in dilated.net.layer3.modules() if isinstance(m, nn.Conv2d))
    f = net.features(torch.randn(2, 3, 64, 96))
    assert f["coarse"].shape == (2, 16, 8, 12) and f["fine"].shape == (2, 8, 16, 24)
    img = torch.randn(1, 3, 50, 70)
    f = net.features(img)
    assert f["coarse"].shape[-2:] == (7, 9) and f["fine"].shape[-2:] == (13, 18)  # ceil(H/8), ceil(H/4)
    # padded internally to layer3's multiple of 16, so the same image padded by hand gives the same cells
    padded = net.features(F.pad(img, (0, 72 - 70, 0, 56 - 50)))
    torch.testing.assert_close(f["coarse"], padded["coarse"][..., :7, :9])
    torch.testing.assert_close(f["fine"], padded["fine"][..., :13, :18])
    # only the coarse head differs from the layer3 source's parameters: it reads the decoder's stride-8 width
    s_dec, s_l3 = net.state_dict(), dilated.state_dict()
    diff = {k for k in s_dec if s_dec[k].shape != s_l3[k].shape}
    assert diff and all(k.startswith("net.coarse_head.") for k in diff)
    assert set(s_dec) == set(s_l3)
    # the coarse loss reaches layer3 through the decoder
    net.train()
    out = net(img, torch.randn(1, 3, 50, 70), _queries(1, 10, 50, 70))
    out["xy1_c"].sum().backward()
    assert net.net.layer3[0].conv1.weight.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="coarse_source=decoder needs model.coarse_stride=8"):
        _net(coarse_source="decoder")
    with pytest.raises(ValueError, match="model.coarse_source='layer4'"):
        _net(coarse_stride=8, coarse_source="layer4")
    from capslight.config import TrainConfig, validate

    tc = OmegaConf.structured(TrainConfig)
    tc.model.coarse_source = "decoder"  # at the default stride 16
    with pytest.raises(ValueError, match=r"model.coarse_source=decoder needs model.coarse_stride=8 \(got 16\)"):
        validate(tc)


def test_stride8_from_the_decoder_costs_fewer_multiply_adds_than_dilated():
    """The point of the decoder source: layer3 runs on a quarter of the cells (counted, not timed)."""
    from torch.utils.flop_counter import FlopCounterMode

    def flops(net):
        with FlopCounterMode(display=False) as fc, torch.no_grad():
            net.features(torch.randn(1, 3, 240, 320))
        return fc.get_total_flops()

    kw = dict(coarse_dim=128, fine_dim=128)
    dec = flops(CAPSNet(coarse_stride=8, coarse_source="decoder", **kw).eval())
    dil = flops(CAPSNet(coarse_stride=8, **kw).eval())
    s16 = flops(CAPSNet(**kw).eval())
    assert dec < 0.75 * dil and dec < 1.05 * s16


def test_dilate_layer_equals_torchvision_replace_stride_with_dilation():
    """torchvision refuses dilation for BasicBlock (ResNet-18/34); on Bottleneck (ResNet-50) our dilate_layer is
    exactly its replace_stride_with_dilation for layer3."""
    from capslight.models.backbone import dilate_layer

    with pytest.raises(NotImplementedError):
        torchvision.models.resnet18(replace_stride_with_dilation=[False, True, False])
    ref = torchvision.models.resnet50(replace_stride_with_dilation=[False, True, False]).eval()
    ours = torchvision.models.resnet50().eval()
    ours.load_state_dict(ref.state_dict())
    dilate_layer(ours.layer3)
    for (n, a), (_, b) in zip(ref.layer3.named_modules(), ours.layer3.named_modules(), strict=True):
        if isinstance(a, nn.Conv2d):
            assert (a.stride, a.dilation, a.padding) == (b.stride, b.dilation, b.padding), n
    x = torch.randn(1, 512, 8, 10)
    with torch.no_grad():
        torch.testing.assert_close(ours.layer3(x), ref.layer3(x), rtol=0, atol=0)
        assert ref.layer3(x).shape[-2:] == (8, 10)


def test_stride8_describe_samples_the_right_cells():
    """Hand-computed: coarse cell (i, j) of a stride-8 map is centred on pixel (8 j + 3.5, 8 i + 3.5); a point
    between two cell centres gets the mean of their (one-hot) descriptors."""
    net = _net(coarse_stride=8)
    h, w = 4, 6  # a 32 x 48 image
    coarse = torch.eye(h * w).T.reshape(1, h * w, h, w)  # cell (i, j) holds the one-hot e_{6 i + j}
    fine = torch.eye(4 * h * 4 * w).T.reshape(1, 16 * h * w, 4 * h, 4 * w)
    feats = {"coarse": coarse, "fine": fine}
    xy = torch.tensor([[[8 * 2 + 3.5, 8 * 1 + 3.5], [8 * 2 + 7.5, 8 * 3 + 3.5], [0.0, 0.0]]])
    d = net.describe(feats, xy, (32, 48), levels=("coarse",))
    want = torch.zeros(3, h * w)
    want[0, 6 * 1 + 2] = 1.0
    want[1, 6 * 3 + 2] = want[1, 6 * 3 + 3] = 0.5 ** 0.5  # halfway between cells (3, 2) and (3, 3)
    want[2, 0] = 1.0  # pixel (0, 0) lies in cell (0, 0), up-left of its centre: clamped to it (border)
    torch.testing.assert_close(d[0], want)
    both = net.describe(feats, xy[:, :1], (32, 48))  # pixel (19.5, 11.5)
    fine_want = torch.zeros(16 * h * w)
    for i in (2, 3):  # stride 4: fine coordinate ((19.5 - 1.5) / 4, (11.5 - 1.5) / 4) = (4.5, 2.5)
        for j in (4, 5):
            fine_want[24 * i + j] = 0.5  # four equal bilinear weights, then unit norm
    torch.testing.assert_close(both[0, 0], torch.cat([want[0], fine_want]) / 2 ** 0.5)


# ------------------------------------------------------------------------------ input_norm (a training lever)
def test_standardize_channels_analytic_batch_and_gradcheck():
    from capslight.models.caps_net import standardize_channels

    # analytic: one channel [0, 2] on two pixels -> mean 1, deviation 1 -> [-1, 1]; a flat channel -> 0
    x = torch.tensor([[[[0.0, 2.0]], [[5.0, 5.0]], [[1.0, 3.0]]]])
    torch.testing.assert_close(standardize_channels(x), torch.tensor([[[[-1.0, 1.0]], [[0.0, 0.0]], [[-1.0, 1.0]]]]),
                               atol=1e-4, rtol=0)
    # invariant to a gain and an offset per image and channel; each image on its own (batch = loop)
    g = torch.Generator().manual_seed(0)
    im = torch.rand(3, 3, 12, 16, generator=g)
    a, b = torch.rand(3, 3, 1, 1, generator=g) + 0.2, torch.randn(3, 3, 1, 1, generator=g)
    # (up to eps / deviation: 1e-5 against a deviation of about 0.06 at the smallest gain)
    torch.testing.assert_close(standardize_channels(im * a + b), standardize_channels(im), atol=5e-4, rtol=0)
    torch.testing.assert_close(standardize_channels(im), torch.cat([standardize_channels(im[i:i + 1])
                                                                    for i in range(3)]))
    torch.autograd.gradcheck(standardize_channels, (torch.rand(2, 3, 4, 5, dtype=torch.float64,
                                                                requires_grad=True),))
    with pytest.raises(ValueError, match=r"\(B, C, H, W\)"):
        standardize_channels(im[0])


def test_input_norm_instance_makes_the_maps_exposure_invariant():
    """input_norm=instance: the maps of a darker, offset copy of an image are those of the image (imagenet: not);
    from_config reads the key, a config without it is the paper's imagenet, a bad value is named."""
    torch.manual_seed(0)
    x = torch.rand(1, 3, 64, 96)
    dark = x * 0.3 - 0.5
    for norm, same in (("instance", True), ("imagenet", False)):
        torch.manual_seed(1)
        net = _net(input_norm=norm).eval()
        with torch.no_grad():
            fa, fb = net.features(x), net.features(dark)
        err = max((fa[k] - fb[k]).abs().max().item() for k in fa)
        assert (err < 1e-3) == same, (norm, err)
    cfg = {"backbone": {"name": "resnet18", "weights": None, "coarse_dim": 16, "fine_dim": 8}}
    assert CAPSNet.from_config(cfg).input_norm == "imagenet"
    assert CAPSNet.from_config({**cfg, "input_norm": "instance"}).input_norm == "instance"
    with pytest.raises(ValueError, match="model.input_norm"):
        _net(input_norm="layer")


# --------------------------------------------------------------------------- the authors' pixel convention, float64
def test_imagenet_v1_and_v2_pick_torchvision_s_members(monkeypatch):
    """``imagenet_v1`` is the authors' (torchvision <= 0.12's pretrained=True), ``imagenet`` torchvision's DEFAULT
    (V2 for ResNet-50); ResNet-18 has no V2 and says so."""
    import torchvision.models._api as api

    asked = []

    def offline(url, *args, **kwargs):
        asked.append(url.rsplit("/", 1)[-1])
        raise urllib.error.URLError("no network")

    monkeypatch.setattr(api, "load_state_dict_from_url", offline)
    enum = torchvision.models.ResNet50_Weights
    for weights, member in (("imagenet_v1", enum.IMAGENET1K_V1), ("imagenet_v2", enum.IMAGENET1K_V2),
                            ("imagenet", enum.DEFAULT)):
        with pytest.raises(RuntimeError, match="could not obtain"):
            _net(backbone="resnet50", weights=weights)
        assert asked[-1] == member.url.rsplit("/", 1)[-1], weights
    assert asked[0] != asked[1] and asked[1] == asked[2]
    with pytest.raises(ValueError, match="no IMAGENET1K_V2 weights for resnet18"):
        _net(weights="imagenet_v2")


@pytest.mark.parametrize("decoder", ["light", "reference"])
def test_pixel_convention_reference_up_samples_with_align_corners(decoder):
    """The decoder's bilinear up-sampling follows the convention: the same weights give different fine maps, and
    the reference's is what align_corners=True interpolation gives (checked on the up-sampling itself)."""
    torch.manual_seed(0)
    a = _net(decoder=decoder).eval()
    b = _net(decoder=decoder, pixel_convention="reference").eval()
    b.load_state_dict(a.state_dict())
    x = torch.randn(1, 3, 64, 96)
    fa, fb = a.features(x), b.features(x)
    assert torch.equal(fa["coarse"], fb["coarse"]) and not torch.allclose(fa["fine"], fb["fine"], atol=1e-4)
    y, like = torch.randn(1, 2, 3, 4), torch.zeros(1, 1, 6, 8)
    assert torch.equal(b.net._up(y, like), F.interpolate(y, size=(6, 8), mode="bilinear", align_corners=True))
    assert torch.equal(a.net._up(y, like), F.interpolate(y, size=(6, 8), mode="bilinear", align_corners=False))
    # the first and last up-sampled cells are the input's corner cells (the convention's defining property)
    up = b.net._up(y, like)
    assert torch.equal(up[..., 0, 0], y[..., 0, 0]) and torch.equal(up[..., -1, -1], y[..., -1, -1])


def test_pixel_convention_reference_samples_query_descriptors_with_zero_padding():
    net = _net(pixel_convention="reference", normalize=False)
    fmap = torch.arange(1.0, 13.0, dtype=torch.float64).view(1, 1, 3, 4)  # a 3x4 coarse map of a 48x64 image
    # cell (i, j) at pixel (63 j / 3, 47 i / 2): corners exact, (31.5, 23.5) between cells (1, 1) and (1, 2); half a
    # cell beyond the last one: half the value (zero padding)
    xy = torch.tensor([[[0.0, 0.0], [63.0, 47.0], [31.5, 23.5], [63.0 + 10.5, 0.0]]], dtype=torch.float64)
    d = net._sample(fmap, xy, "coarse")[0, :, 0]
    torch.testing.assert_close(d, torch.tensor([1.0, 12.0, 6.5, 4.0 / 2], dtype=torch.float64),
                               rtol=0, atol=1e-12)
    border = _net(normalize=False)._sample(fmap, xy[:, 3:], "coarse")[0, 0, 0]
    assert border == 4.0  # capslight's border padding repeats the edge


def test_a_float64_network_stays_float64_end_to_end():
    torch.manual_seed(0)
    for conv in ("capslight", "reference"):
        net = _net(normalize=False, std_mode="reference", window="reference", pixel_convention=conv,
                   variance="one_pass").double().train()
        x0, x1 = torch.randn(1, 3, 64, 64, dtype=torch.float64), torch.randn(1, 3, 64, 64, dtype=torch.float64)
        q = torch.tensor([[[10.0, 20.0], [40.5, 33.25]]], dtype=torch.float64)
        out = net(x0, x1, q)
        for k, v in out.items():
            if torch.is_tensor(v):
                assert v.dtype == torch.float64, (conv, k)
        assert all(v.dtype == torch.float64 for f in (out["feats0"], out["feats1"]) for v in f.values())


def _caps_paper_cfg(size):
    from hydra import compose, initialize_config_dir

    from capslight.config import register_configs
    from tests.conftest import CONF_DIR

    register_configs()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="train", overrides=["experiment=caps_paper", "model.backbone.weights=null",
                                                       f"data.image_size=[{size},{size}]",
                                                       "paths.output_dir=/tmp/capslight-test"])


def test_caps_paper_in_float64_matches_values_worked_out_by_hand():
    """experiment=caps_paper (CAPSModule(cfg), double) on constructed 64x64 maps, against closed forms.

    The authors' convention: a map of w cells puts cell j at pixel 63 j / (w - 1), normalised u = x / 31.5 - 1.
    Image 0's maps are constant (c0, cf), image 1's coarse map is -(j - 1)^2 - (i - 2)^2 and its fine map 0.5 k
    (column k), so every distribution is a product of two 1-D softmaxes. F maps x0 to the line y = y0 + 1. The
    tolerance (1e-12) is far below float32's rounding: any float32 step on the way fails it.
    """
    from capslight.config import validate
    from capslight.training.module import CAPSModule

    cfg = _caps_paper_cfg(64)
    validate(cfg)
    assert cfg.trainer.precision == "32-true" and cfg.model.channels_last is False
    mod = CAPSModule(cfg).double()
    c0, cf, alpha = 2.0, 1.0, 0.5
    i, j = torch.meshgrid(torch.arange(4.0), torch.arange(4.0), indexing="ij")
    k = torch.arange(16.0).expand(16, 16)
    dd = dict(dtype=torch.float64)
    feats0 = {"coarse": torch.full((1, 1, 4, 4), c0, **dd), "fine": torch.full((1, 1, 16, 16), cf, **dd)}
    feats1 = {"coarse": (-(j - 1) ** 2 - (i - 2) ** 2).to(**dd).view(1, 1, 4, 4),
              "fine": (alpha * k).to(**dd).view(1, 1, 16, 16)}
    q = torch.tensor([[[21.0, 42.0], [42.0, 21.0]]], **dd)  # coarse cells (i, j) = (2, 1) and (1, 2)
    out = mod.net.forward_from_features(feats0, feats1, q)

    def softmax(s):
        e = [math.exp(v - max(s)) for v in s]
        return [v / sum(e) for v in e]

    def moments(p, u):  # the authors' one pass
        m = sum(a * b for a, b in zip(p, u))
        return m, sum(a * b * b for a, b in zip(p, u)) - m * m

    px = lambda u: (u + 1) * 31.5  # noqa: E731
    uc = [-1 + 2 * t / 3 for t in range(4)]
    mx, vx = moments(softmax([-c0 * (t - 1) ** 2 for t in range(4)]), uc)
    my, vy = moments(softmax([-c0 * (t - 2) ** 2 for t in range(4)]), uc)
    xy1_c, std_c = (px(mx), px(my)), math.sqrt(vx) + math.sqrt(vy)
    # backward coarse: image 1's descriptor at its peak (1, 2) is 0: uniform over image 0's 16 cells
    std_lc = 2 * math.sqrt(sum(u * u for u in uc) / 4)
    # fine window at the coarse peak (u = -1/3, 1/3) +- 0.125: fine index (u + 1) 15 / 2, value 0.5 * index
    ux = [-1 / 3 - 0.125, -1 / 3 + 0.125]
    fx, fvx = moments(softmax([cf * alpha * (u + 1) * 7.5 for u in ux]), ux)
    xy1_f, std_f = (px(fx), px(1 / 3)), math.sqrt(fvx) + 0.125
    want = {"xy1_c": [xy1_c, xy1_c], "std1_c": [std_c, std_c], "xy0_c_cycle": [(31.5, 31.5)] * 2,
            "std0_c_cycle": [std_lc, std_lc], "center1_f": [(21.0, 42.0)] * 2, "xy1_f": [xy1_f, xy1_f],
            "std1_f": [std_f, std_f], "xy0_f_cycle": [(21.0, 42.0), (42.0, 21.0)], "std0_f_cycle": [0.25, 0.25]}
    for key, v in want.items():
        assert out[key].dtype == torch.float64, key
        torch.testing.assert_close(out[key][0], torch.tensor(v, **dd), rtol=0, atol=1e-12, msg=key)

    fm = torch.tensor([[[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 1.0]]], **dd)  # l = (0, -1, y0 + 1)
    batch = {"F": fm, "query0": q, "query_mask": torch.ones(1, 2, dtype=torch.bool),
             "image0": torch.zeros(1, 3, 64, 64, **dd)}
    res = mod.loss_fn(out, batch)
    d_c = [abs(xy1_c[1] - 43.0), abs(xy1_c[1] - 22.0)]  # both < 0.5 * 64; only the first < 0.025 * 64 and < 8
    assert d_c[0] < 1.6 < 8 < d_c[1] < 32
    one = 1 / (1 + 1e-8)  # both queries weighted: mean(w) = 1, then w / (mean(w) + 1e-8)
    half = 1 / (0.5 + 1e-8)  # one query of two: mean(w) = 1/2
    hand = {"coarse/epipolar": one * (d_c[0] + d_c[1]) / 2 / 64,
            "fine/epipolar": half * abs(xy1_f[1] - 43.0) / 2 / 64,
            "coarse/cycle": half * math.hypot(31.5 - 21.0, 31.5 - 42.0) / 2 / 64, "fine/cycle": 0.0}
    hand["total"] = hand["coarse/epipolar"] + hand["fine/epipolar"] + 0.1 * (hand["coarse/cycle"] + hand["fine/cycle"])
    for key, v in hand.items():
        assert res[key].dtype == torch.float64, key
        assert abs(res[key].item() - v) < 1e-12, (key, res[key].item(), v)


def test_fuse_scales_fuses_each_level_and_keeps_the_layout():
    """``fuse_scales``: one scale passes through, identical descriptors fuse to themselves, each level is the
    re-normalised sum of its unit slices at its layout factor (analytic), one level alone is the normalised sum,
    rows fuse as they would one by one, float64 gradcheck, and mismatched shapes are named."""
    net = _net(descriptor_coarse_weight=0.5).eval()
    f = net.features(torch.randn(2, 3, 64, 96))
    g = net.features(torch.randn(2, 3, 64, 96))
    xy = torch.tensor([[[3.0, 7.5], [40.25, 20.0], [90.0, 60.0]]]).expand(2, 3, 2)
    a, b = net.describe(f, xy, (64, 96)), net.describe(g, xy, (64, 96))
    assert net.fuse_scales([a]) is a
    torch.testing.assert_close(net.fuse_scales([a, a, a]), a)
    fused = net.fuse_scales([a, b])
    s = level_scales(0.5)
    ca, cb = a[..., :16] / s["coarse"], b[..., :16] / s["coarse"]  # the unit coarse slices
    fa, fb = a[..., 16:] / s["fine"], b[..., 16:] / s["fine"]
    want = torch.cat([(ca + cb) / (ca + cb).norm(dim=-1, keepdim=True) * s["coarse"],
                      (fa + fb) / (fa + fb).norm(dim=-1, keepdim=True) * s["fine"]], -1)
    torch.testing.assert_close(fused, want)
    torch.testing.assert_close(fused.norm(dim=-1), torch.ones(2, 3))
    torch.testing.assert_close(fused[..., :16].norm(dim=-1), torch.full((2, 3), s["coarse"]))
    # another weight given to the call: that weight's factors
    torch.testing.assert_close(net.fuse_scales([a, b], coarse_weight=1.0)[..., :16].norm(dim=-1),
                               torch.full((2, 3), 1 / math.sqrt(2)))
    fine_a = net.describe(f, xy, (64, 96), levels=("fine",))
    fine_b = net.describe(g, xy, (64, 96), levels=("fine",))
    torch.testing.assert_close(net.fuse_scales([fine_a, fine_b], levels=("fine",)),
                               torch.nn.functional.normalize(fine_a + fine_b, dim=-1))
    # batch against loop
    rows = torch.stack([net.fuse_scales([a[i], b[i]]) for i in range(2)])
    torch.testing.assert_close(rows, fused)
    da, db = a[:1].double().requires_grad_(), b[:1].double().requires_grad_()
    torch.autograd.gradcheck(lambda x, y: net.fuse_scales([x, y]), (da, db))
    with pytest.raises(ValueError, match="shapes differ"):
        net.fuse_scales([a, b[:, :2]])
    with pytest.raises(ValueError, match="at least one"):
        net.fuse_scales([])
    with pytest.raises(ValueError, match="model.descriptor_scales"):
        _net(descriptor_scales=[1.0, 1.0])
    assert _net().descriptor_scales == (1.0,) and _net(descriptor_scales=[1, 2]).descriptor_scales == (1.0, 2.0)


def test_layer3_blocks_keeps_the_first_blocks_and_their_weights(tmp_path):
    torch.manual_seed(2)
    ref = torchvision.models.resnet18()
    path = tmp_path / "resnet18.pth"
    torch.save(ref.state_dict(), path)
    full = _net(weights=str(path), coarse_stride=8).eval()
    one = _net(weights=str(path), coarse_stride=8, layer3_blocks=1).eval()
    assert len(full.net.layer3) == 2 and len(one.net.layer3) == 1
    # the kept block is layer3's first, with its weights, dilated like the whole layer at stride 8
    torch.testing.assert_close(one.net.layer3[0].conv1.weight, ref.layer3[0].conv1.weight)
    assert one.net.layer3[0].conv2.dilation == full.net.layer3[0].conv2.dilation
    dropped = {k for k in full.state_dict() if k.startswith("net.layer3.1.")}
    assert dropped and set(full.state_dict()) - set(one.state_dict()) == dropped
    # the same maps as the full network with its second block replaced by the identity
    full.net.layer3[1] = nn.Identity()
    full.load_state_dict(one.state_dict())  # the heads are drawn at random: give both the same
    img = torch.randn(1, 3, 48, 64)
    for level in ("coarse", "fine"):
        torch.testing.assert_close(one.features(img)[level], full.features(img)[level])
    # all blocks is the default
    assert len(_net(layer3_blocks=2).net.layer3) == 2


@pytest.mark.parametrize("bad", [0, 3, True, 1.5])
def test_layer3_blocks_out_of_range_is_a_named_error(bad):
    with pytest.raises(ValueError, match=r"model\.backbone\.layer3_blocks=.* from 1 to 2 \(the blocks of resnet18"):
        _net(layer3_blocks=bad)


def test_from_config_reads_layer3_blocks():
    cfg = OmegaConf.structured(ModelConfig)
    cfg.backbone.layer3_blocks = 1
    assert len(CAPSNet.from_config(cfg).net.layer3) == 1
    assert len(CAPSNet.from_config(OmegaConf.structured(ModelConfig)).net.layer3) == 2
