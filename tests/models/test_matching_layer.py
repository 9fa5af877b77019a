"""The differentiable matching layer: analytic distributions, gradients, batch vs loop, the fine window."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from capslight.geometry import feature_to_image, sample_at_pixels
from capslight.models import matching_layer as matching_mod
from capslight.models.matching_layer import (
    WINDOW_DENSE_MAX_ELEMS,
    Matcher,
    WindowCorrelation,
    cell_centers,
    match_full,
    match_window,
    resolve_window_impl,
    similarity_scores,
    softmax_expectation,
    window_cells,
    window_correlation,
    window_origin,
    window_size,
)


def _unit(x: torch.Tensor, dim: int) -> torch.Tensor:
    return F.normalize(x, dim=dim)


def test_peaked_distribution_gives_the_peak_and_zero_variance():
    coords = cell_centers(5, 7, 4)
    scores = torch.zeros(2, 3, 35)
    peaks = torch.tensor([[0, 17, 34], [5, 6, 20]])
    scores.scatter_(-1, peaks[..., None], 1e3)
    _, mean, var = softmax_expectation(scores, coords)
    torch.testing.assert_close(mean, coords[peaks])
    assert var.abs().max() < 1e-6


def test_uniform_over_full_map_has_analytic_mean_and_variance():
    h, w, s = 6, 10, 16
    fmap = torch.ones(1, 4, h, w)  # every cell has the same descriptor -> uniform distribution
    desc = torch.randn(1, 5, 4)
    m = match_full(desc, fmap, stride=s, temperature=0.1)
    centre = torch.tensor([s * (w - 1) / 2 + (s - 1) / 2, s * (h - 1) / 2 + (s - 1) / 2])
    torch.testing.assert_close(m.xy, centre.expand(1, 5, 2))
    var = s**2 * (w**2 - 1) / 12 + s**2 * (h**2 - 1) / 12  # per-axis variance of a uniform grid, summed
    torch.testing.assert_close(m.var, torch.full((1, 5), var), rtol=1e-5, atol=1e-3)
    torch.testing.assert_close(m.std, m.var.sqrt())


@pytest.mark.parametrize("n", [4, 8])
def test_uniform_window_gives_window_centre_and_analytic_variance(n):
    s = 4
    fmap = torch.ones(2, 3, 30, 40)
    desc = torch.randn(2, 4, 3)
    # Coarse cell centres (16 j + 7.5), as window_center=argmax gives, away from the border: an even window is
    # centred exactly on them.
    centers = torch.tensor([[23.5, 39.5], [55.5, 39.5], [103.5, 71.5], [71.5, 55.5]]).expand(2, 4, 2)
    m = match_window(desc, fmap, centers, n, s, temperature=0.1)
    torch.testing.assert_close(m.xy, centers)
    var = 2 * s**2 * (n**2 - 1) / 12
    torch.testing.assert_close(m.var, torch.full((2, 4), var), rtol=1e-5, atol=1e-4)


def test_neg_distance_scores_are_negative_euclidean_distances():
    gen = torch.Generator().manual_seed(0)
    desc = torch.randn(2, 5, 8, generator=gen, dtype=torch.float64)
    fmap = torch.randn(2, 8, 3, 4, generator=gen, dtype=torch.float64)
    got = similarity_scores(desc, fmap, "neg_distance")
    want = -torch.cdist(desc, fmap.flatten(2).transpose(1, 2))
    torch.testing.assert_close(got, want)
    torch.testing.assert_close(similarity_scores(desc, fmap), desc @ fmap.flatten(2))


def test_temperature_sharpens_the_distribution():
    gen = torch.Generator().manual_seed(1)
    desc = _unit(torch.randn(1, 20, 16, generator=gen), -1)
    fmap = _unit(torch.randn(1, 16, 6, 8, generator=gen), 1)
    hot = match_full(desc, fmap, 16, temperature=1.0)
    cold = match_full(desc, fmap, 16, temperature=0.05)
    # the peak probability of softmax(s / T) grows as T falls; unit correlations / 1 stay nearly uniform
    assert (cold.peak_prob > hot.peak_prob).all()
    assert hot.peak_prob.max() < 8.0 / 48  # at most e^2 times the others' mean on 48 cells


def _tiny_problem(dtype=torch.float64):
    gen = torch.Generator().manual_seed(2)
    f0 = torch.randn(1, 3, 6, 7, generator=gen, dtype=dtype, requires_grad=True)
    f1 = torch.randn(1, 3, 6, 7, generator=gen, dtype=dtype, requires_grad=True)
    q = torch.rand(1, 4, 2, generator=gen, dtype=dtype) * torch.tensor([27.0, 23.0], dtype=dtype)
    return f0, f1, q


def test_gradcheck_full_matching_reaches_both_maps():
    f0, f1, q = _tiny_problem()

    def fn(a, b):
        d = _unit(sample_at_pixels(a, q, (24, 28)), -1)
        m = match_full(d, _unit(b, 1), stride=4, temperature=0.5)
        return m.xy, m.std

    assert torch.autograd.gradcheck(fn, (f0, f1), eps=1e-6, atol=1e-5)
    xy, std = fn(f0, f1)
    (xy.sum() + std.sum()).backward()
    assert f0.grad.abs().sum() > 0 and f1.grad.abs().sum() > 0


def test_gradcheck_window_matching_reaches_both_maps():
    f0, f1, q = _tiny_problem()
    centers = torch.tensor([[9.5, 9.5], [13.5, 5.5], [1.5, 21.5], [25.5, 1.5]], dtype=torch.float64)[None]

    def fn(a, b):
        d = _unit(sample_at_pixels(a, q, (24, 28)), -1)
        m = match_window(d, _unit(b, 1), centers, n=3, stride=4, temperature=0.5, similarity="neg_distance")
        return m.xy, m.std

    assert torch.autograd.gradcheck(fn, (f0, f1), eps=1e-6, atol=1e-5)


def test_batch_equals_loop():
    gen = torch.Generator().manual_seed(3)
    desc = _unit(torch.randn(3, 11, 8, generator=gen), -1)
    fmap = _unit(torch.randn(3, 8, 12, 16, generator=gen), 1)
    centers = torch.rand(3, 11, 2, generator=gen) * torch.tensor([63.0, 47.0])
    mf = match_full(desc, fmap, 4, 0.1)
    mw = match_window(desc, fmap, centers, 4, 4, 0.1)
    for b in range(3):
        lf = match_full(desc[b:b + 1], fmap[b:b + 1], 4, 0.1)
        lw = match_window(desc[b:b + 1], fmap[b:b + 1], centers[b:b + 1], 4, 4, 0.1)
        for got, want in ((mf, lf), (mw, lw)):
            torch.testing.assert_close(got.xy[b:b + 1], want.xy)
            torch.testing.assert_close(got.var[b:b + 1], want.var)
            torch.testing.assert_close(got.peak_xy[b:b + 1], want.peak_xy)


def test_window_equals_full_matching_restricted_to_the_window():
    # Renormalising the full distribution over the window's cells must give the window's distribution.
    gen = torch.Generator().manual_seed(4)
    desc = _unit(torch.randn(1, 6, 8, generator=gen, dtype=torch.float64), -1)
    fmap = _unit(torch.randn(1, 8, 10, 12, generator=gen, dtype=torch.float64), 1)
    centers = torch.rand(1, 6, 2, generator=gen, dtype=torch.float64) * torch.tensor([47.0, 39.0])
    n = 4
    origin = window_origin(centers, n, (10, 12), 4)
    idx, coords = window_cells(origin, n, 12, 4)
    prob_full, _, _ = softmax_expectation(similarity_scores(desc, fmap), cell_centers(10, 12, 4, dtype=torch.float64),
                                          0.2)
    p = prob_full.gather(-1, idx)
    p = p / p.sum(-1, keepdim=True)
    want = (p[..., None] * coords.double()).sum(-2)
    got = match_window(desc, fmap, centers, n, 4, 0.2).xy
    torch.testing.assert_close(got, want)


def test_fine_window_contains_true_match_when_coarse_cell_is_right():
    # Any true match, anywhere in a 240x320 image (borders included): the window centred on its coarse cell
    # (what a correct coarse argmax gives) contains it, with the paper's window (1/8 of the fine map).
    gen = torch.Generator().manual_seed(5)
    H, W = 240, 320
    xy = torch.rand(1, 2000, 2, generator=gen) * torch.tensor([W - 1.0, H - 1.0]) - 0.49
    cell = torch.floor((xy + 0.5) / 16)
    coarse_peak = feature_to_image(cell, 16)
    n = window_size((H // 4, W // 4), 0.125)
    assert n == 8
    origin = window_origin(coarse_peak, n, (H // 4, W // 4), 4)
    _, coords = window_cells(origin, n, W // 4, 4)
    lo = coords.amin(-2) - 2.0  # the window's cells cover +-2 px around their centres
    hi = coords.amax(-2) + 2.0
    assert ((xy >= lo) & (xy <= hi)).all()
    # and a match is not in the window of a coarse cell two cells away
    far = window_origin(coarse_peak + 32.0, n, (H // 4, W // 4), 4)
    _, far_coords = window_cells(far, n, W // 4, 4)
    inside_far = ((xy >= far_coords.amin(-2) - 2) & (xy <= far_coords.amax(-2) + 2)).all(-1)
    interior = (xy[..., 0] < W - 64) & (xy[..., 1] < H - 64)
    assert not inside_far[interior].any()


def test_window_is_shifted_inside_the_map():
    origin = window_origin(torch.tensor([[[-0.5, -0.5], [1000.0, 1000.0]]]), 8, (60, 80), 4)
    assert origin.tolist() == [[[0, 0], [72, 52]]]


def test_bf16_autocast_keeps_float32_expectation():
    gen = torch.Generator().manual_seed(6)
    desc = _unit(torch.randn(2, 50, 32, generator=gen), -1)
    fmap = _unit(torch.randn(2, 32, 15, 20, generator=gen), 1)
    ref = match_full(desc, fmap, 16, 0.1)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        m = match_full(desc, fmap, 16, 0.1)
    assert m.xy.dtype == torch.float32 and m.var.dtype == torch.float32
    # bf16 scores (8-bit mantissa) move the expectation a little, far less than a coarse cell
    assert (m.xy - ref.xy).abs().max() < 4.0
    assert torch.isfinite(m.std).all()


def test_bad_inputs_raise_value_error_naming_the_argument():
    desc, fmap = torch.randn(2, 5, 8), torch.randn(3, 8, 4, 4)
    with pytest.raises(ValueError, match="batch sizes"):
        match_full(desc, fmap, 4)
    with pytest.raises(ValueError, match="descriptor dims"):
        match_full(torch.randn(3, 5, 7), fmap, 4)
    with pytest.raises(ValueError, match="similarity"):
        Matcher(similarity="cosine")
    with pytest.raises(ValueError, match="temperature"):
        Matcher(temperature=0.0)
    with pytest.raises(ValueError, match="window"):
        match_window(torch.randn(3, 5, 8), fmap, torch.zeros(3, 5, 2), n=5, stride=4)
    with pytest.raises(ValueError, match="center_xy"):
        match_window(torch.randn(3, 5, 8), fmap, torch.zeros(3, 4, 2), n=2, stride=4)
    with pytest.raises(ValueError, match="window_frac"):
        window_size((60, 80), 0.0)


def _valid_train_config():
    """The schema with the default supervision (the bare schema leaves its terms to conf/supervision)."""
    from omegaconf import OmegaConf

    from capslight.config import SupervisionConfig, TrainConfig

    cfg = OmegaConf.structured(TrainConfig)
    cfg.supervision = OmegaConf.structured(SupervisionConfig)
    return cfg


# ------------------------------------------------------------------------ low-memory fine window (window_impl)
def _window_problem(b=2, n_q=7, c=8, h=12, w=10, stride=4, seed=0):
    gen = torch.Generator().manual_seed(seed)
    desc = _unit(torch.randn(b, n_q, c, generator=gen, dtype=torch.float64), -1)
    fmap = _unit(torch.randn(b, c, h, w, generator=gen, dtype=torch.float64), 1)
    # centres anywhere, also off the map, so that windows are shifted inside and overlap
    center = torch.rand(b, n_q, 2, generator=gen, dtype=torch.float64) * torch.tensor([w * stride + 20.0,
                                                                                         h * stride + 20.0]) - 10
    return desc, fmap, center


@pytest.mark.parametrize("similarity", ["correlation", "neg_distance"])
def test_lowmem_window_equals_dense_values_and_gradients(similarity):
    desc, fmap, center = _window_problem()
    outs = {}
    for impl, chunk in (("dense", 2**22), ("lowmem", 3 * 2 * 7 * 8), ("lowmem", 1)):  # several chunks; one cell each
        d, f = desc.clone().requires_grad_(), fmap.clone().requires_grad_()
        r = match_window(d, f, center, 4, 4, 0.1, similarity, impl=impl, chunk_elems=chunk)
        (r.xy.pow(2).sum() + r.std.sum()).backward()
        outs[(impl, chunk)] = (r, d.grad, f.grad)
    r0, gd0, gf0 = outs[("dense", 2**22)]
    assert gd0.abs().sum() > 0 and gf0.abs().sum() > 0
    for key in [k for k in outs if k[0] == "lowmem"]:
        r1, gd1, gf1 = outs[key]
        for name in ("xy", "var", "std", "peak_xy", "peak_prob"):
            torch.testing.assert_close(getattr(r1, name), getattr(r0, name), atol=1e-10, rtol=1e-10)
        torch.testing.assert_close(gd1, gd0, atol=1e-10, rtol=1e-10)
        torch.testing.assert_close(gf1, gf0, atol=1e-10, rtol=1e-10)


@pytest.mark.parametrize("similarity", ["correlation", "neg_distance"])
def test_gradcheck_lowmem_window_matching(similarity):
    f0, f1, q = _tiny_problem()
    centers = torch.tensor([[9.5, 9.5], [13.5, 5.5], [1.5, 21.5], [25.5, 1.5]], dtype=torch.float64)[None]

    def fn(a, b):
        d = _unit(sample_at_pixels(a, q, (24, 28)), -1)
        m = match_window(d, _unit(b, 1), centers, n=3, stride=4, temperature=0.5, similarity=similarity,
                         impl="lowmem", chunk_elems=4 * 3 * 2)  # chunks of 2 of the 9 cells
        return m.xy, m.std

    assert torch.autograd.gradcheck(fn, (f0, f1), eps=1e-6, atol=1e-5)


def test_gradcheck_window_correlation_with_repeated_cells():
    gen = torch.Generator().manual_seed(1)
    desc = torch.randn(2, 5, 4, generator=gen, dtype=torch.float64, requires_grad=True)
    fmap = torch.randn(2, 4, 3, 5, generator=gen, dtype=torch.float64, requires_grad=True)
    idx = torch.randint(0, 15, (2, 5, 6), generator=gen)  # repeated cells exercise the index_add accumulation
    want = torch.einsum("bnc,bcnk->bnk", desc, fmap.flatten(2)[:, :, None, :].expand(-1, -1, 5, -1)
                        .gather(-1, idx[:, None].expand(-1, 4, -1, -1)))
    torch.testing.assert_close(window_correlation(desc, fmap, idx, 2 * 5 * 4 * 4), want)
    assert torch.autograd.gradcheck(lambda d, f: WindowCorrelation.apply(d, f, idx, 2 * 5 * 4 * 4), (desc, fmap))


def test_auto_picks_dense_for_small_and_lowmem_for_large_problems(monkeypatch):
    # the intended sizes: fine maps of 320x240 (60x80) and 640x480 (120x160) images, default threshold
    assert resolve_window_impl("auto", 2, 500, (60, 80)) == "dense"  # 4.8M: the bench's quick training step
    assert resolve_window_impl("auto", 2, 1000, (60, 80)) == "lowmem"
    assert resolve_window_impl("auto", 4, 500, (60, 80)) == "lowmem"  # data=synth
    assert resolve_window_impl("auto", 6, 500, (120, 160)) == "lowmem"  # data=megadepth (57.6M)
    assert resolve_window_impl("auto", 1, 1000, (60, 80)) == "dense"  # the threshold counts pairs x queries
    assert resolve_window_impl("dense", 6, 500, (120, 160)) == "dense"
    assert resolve_window_impl("lowmem", 1, 1, (2, 2)) == "lowmem"
    assert resolve_window_impl("auto", 2, 10, (5, 5), dense_max_elems=500) == "dense"  # == threshold: dense
    assert resolve_window_impl("auto", 2, 10, (5, 6), dense_max_elems=500) == "lowmem"
    # and match_window / Matcher really take the path resolve_window_impl names
    calls = []
    real = matching_mod._window_scores_lowmem
    monkeypatch.setattr(matching_mod, "_window_scores_lowmem", lambda *a: calls.append(1) or real(*a))
    desc, fmap, center = _window_problem(b=2, n_q=7, h=12, w=10)  # B * N * h * w = 1680
    for max_elems, want in ((1680, 0), (1679, 1)):
        calls.clear()
        Matcher(temperature=0.1, window_dense_max_elems=max_elems).window(desc, fmap, center, 4, 4)
        assert len(calls) == want, max_elems
    assert WINDOW_DENSE_MAX_ELEMS > 0


def test_lowmem_window_under_bf16_autocast_is_float32():
    gen = torch.Generator().manual_seed(6)
    desc = _unit(torch.randn(2, 50, 32, generator=gen), -1)
    fmap = _unit(torch.randn(2, 32, 15, 20, generator=gen), 1)
    centers = torch.rand(2, 50, 2, generator=gen) * torch.tensor([79.0, 59.0])
    ref = match_window(desc, fmap, centers, 4, 4, 0.1, impl="dense")
    with torch.autocast("cpu", dtype=torch.bfloat16):
        m = match_window(desc, fmap, centers, 4, 4, 0.1, impl="lowmem")
    assert m.xy.dtype == torch.float32 and m.var.dtype == torch.float32
    torch.testing.assert_close(m.xy, ref.xy, atol=1e-4, rtol=1e-5)  # the window correlation stays float32


def test_window_impl_is_validated_and_reaches_the_network():
    from omegaconf import OmegaConf

    from capslight.config import TrainConfig, validate
    from capslight.models.caps_net import CAPSNet

    with pytest.raises(ValueError, match="window_impl"):
        Matcher(window_impl="sparse")
    with pytest.raises(ValueError, match="window_impl"):
        match_window(torch.randn(1, 2, 3), torch.randn(1, 3, 4, 4), torch.zeros(1, 2, 2), 2, 4, impl="sparse")
    with pytest.raises(ValueError, match="window_dense_max_elems"):
        Matcher(window_dense_max_elems=-1)
    cfg = _valid_train_config()
    validate(cfg)
    cfg.model.matching.window_impl = "sparse"
    with pytest.raises(ValueError, match=r"model\.matching\.window_impl"):
        validate(cfg)
    net = CAPSNet.from_config({"backbone": {"name": "resnet18", "coarse_dim": 8, "fine_dim": 8},
                               "matching": {"window_impl": "lowmem", "window_dense_max_elems": 123}})
    assert net.matcher.window_impl == "lowmem" and net.matcher.window_dense_max_elems == 123
    assert CAPSNet.from_config(OmegaConf.structured(TrainConfig).model).matcher.window_impl == "auto"


# ------------------------------------------------------- reference-fidelity switches (docs/reference-differences.md)
def test_window_side_is_even_so_a_coarse_peak_centres_it():
    # round(7.5) = 8 at 320x240 (unchanged); 0.125 * 120 = 15 at 640x480 -> 16 (15 could not be centred)
    assert window_size((60, 80), 0.125) == 8 and window_size((120, 160), 0.125) == 16
    assert window_size((60, 80), 0.1) == 6 and window_size((4, 4), 0.1) == 2 and window_size((3, 9), 1.0) == 3


@pytest.mark.parametrize("fine_hw", [(60, 80), (120, 160), (36, 52)])
def test_uniform_window_at_a_coarse_peak_is_centred_on_it(fine_hw):
    # An odd n (15 at 640x480 unless window_size keeps it even) puts the window at the coarse cell centre + (2, 2) px.
    h, w = fine_hw
    fmap = torch.ones(1, 3, h, w)
    n = window_size(fine_hw, 0.125)
    centers = torch.tensor([[[16.0 * 3 + 7.5, 16.0 * 2 + 7.5], [16.0 * 4 + 7.5, 16.0 * 5 + 7.5]]])
    m = match_window(torch.randn(1, 2, 3), fmap, centers, n, 4, temperature=0.1)
    torch.testing.assert_close(m.xy, centers)


def _two_cell_problem(dtype=torch.float64):
    """A 2 x 4 map (stride 4: a 16 x 8 image): probability 1/2 at the cells centred on (1.5, 1.5) and (5.5, 5.5)."""
    fmap = torch.full((1, 1, 2, 4), -1000.0, dtype=dtype)
    fmap[0, 0, 0, 0] = fmap[0, 0, 1, 1] = 0.0
    return torch.ones(1, 1, 1, dtype=dtype), fmap


def test_reference_std_is_the_sum_of_axis_stds_in_normalised_units():
    desc, fmap = _two_cell_problem()
    ours = match_full(desc, fmap, 4, temperature=1.0)
    ref = match_full(desc, fmap, 4, temperature=1.0, std_mode="reference")
    # var_x = var_y = 2^2 = 4 px^2 (two points 4 px apart on each axis, weight 1/2 each)
    torch.testing.assert_close(ours.var, torch.tensor([[8.0]], dtype=torch.float64))
    torch.testing.assert_close(ours.std, torch.tensor([[8.0 ** 0.5]], dtype=torch.float64))
    # in normalised units a pixel is 2/16 in x and 2/8 in y: 2 * 2/16 + 2 * 2/8 = 0.75
    torch.testing.assert_close(ref.std, torch.tensor([[0.75]], dtype=torch.float64))
    torch.testing.assert_close(ref.xy, ours.xy)
    torch.testing.assert_close(ref.var, ours.var)
    # one axis with no spread: its term is the floor sqrt(1e-10)
    fmap2 = torch.full((1, 1, 2, 4), -1000.0, dtype=torch.float64)
    fmap2[0, 0, 0, 0] = fmap2[0, 0, 0, 1] = 0.0
    ref2 = match_full(desc, fmap2, 4, temperature=1.0, std_mode="reference")
    torch.testing.assert_close(ref2.std, torch.tensor([[2 * 2 / 16 + 1e-5]], dtype=torch.float64))


@pytest.mark.parametrize("window", ["grid", "reference"])
def test_gradcheck_reference_std(window):
    f0, f1, q = _tiny_problem()
    centers = torch.tensor([[9.5, 9.5], [13.5, 5.5], [1.5, 21.5], [25.5, 1.5]], dtype=torch.float64)[None]
    m = Matcher(temperature=0.5, std_mode="reference", window=window, window_frac=0.5)

    def fn(a, b):
        d = _unit(sample_at_pixels(a, q, (24, 28)), -1)
        full = m.full(d, _unit(b, 1), 4)
        win = m.window(d, _unit(b, 1), centers, 4)
        return full.std, win.std, win.xy

    assert torch.autograd.gradcheck(fn, (f0, f1), eps=1e-6, atol=1e-5)


def test_reference_window_offsets_by_hand():
    # 60 x 80 fine map (320 x 240 image), f = 1/8: int(7.5) = 7 rows, int(10) = 10 columns over +-f normalised units
    off = matching_mod.reference_window_offsets((60, 80), 0.125, 4, dtype=torch.float64)
    assert off.shape == (70, 2)
    torch.testing.assert_close(off[:10, 0], torch.linspace(-20, 20, 10, dtype=torch.float64))  # +-0.125 * 320 / 2
    torch.testing.assert_close(off[::10, 1], torch.tensor([-15.0, -10, -5, 0, 5, 10, 15], dtype=torch.float64))
    torch.testing.assert_close(off.mean(0), torch.zeros(2, dtype=torch.float64))  # symmetric about the centre
    with pytest.raises(ValueError, match="at least 2 samples"):
        matching_mod.reference_window_offsets((8, 80), 0.125, 4)


def test_reference_window_on_a_uniform_map_is_centred_on_any_point():
    fmap = torch.ones(1, 2, 60, 80, dtype=torch.float64)
    centers = torch.tensor([[[100.3, 50.7], [161.0, 119.5]]], dtype=torch.float64)  # off the cell grid
    m = matching_mod.match_window_reference(torch.ones(1, 2, 2, dtype=torch.float64), fmap, centers, 0.125, 4,
                                            temperature=1.0)
    torch.testing.assert_close(m.xy, centers)
    # evenly spaced points: variance spacing^2 (n^2 - 1) / 12 per axis
    var = (40 / 9) ** 2 * 99 / 12 + 5.0 ** 2 * 48 / 12
    torch.testing.assert_close(m.var, torch.full((1, 2), var, dtype=torch.float64))


def test_reference_window_samples_outside_the_map_get_zero_descriptors():
    # 8 x 8 map of ones (a 32 x 32 image), f = 1/4: 2 x 2 samples at +-4 px. Centre (0.5, 15.5): the samples at
    # x = -3.5 fall outside the image (both bilinear neighbours are padding: score 0); those at x = 4.5 score
    # ln 3. So p = 3/8 at x = 4.5 and 1/8 at x = -3.5 (twice each): E[x] = 0.75 * 4.5 - 0.25 * 3.5 = 2.5.
    fmap = torch.full((1, 1, 8, 8), math.log(3.0), dtype=torch.float64)
    m = matching_mod.match_window_reference(torch.ones(1, 1, 1, dtype=torch.float64), fmap,
                                            torch.tensor([[[0.5, 15.5]]], dtype=torch.float64), 0.25, 4,
                                            temperature=1.0)
    torch.testing.assert_close(m.xy, torch.tensor([[[2.5, 15.5]]], dtype=torch.float64))
    torch.testing.assert_close(m.peak_prob, torch.tensor([[3 / 8]], dtype=torch.float64))
    assert m.peak_xy[0, 0, 0] == 4.5
    # var_x = 0.75 * 2^2 + 0.25 * 6^2 = 12, var_y = 16
    torch.testing.assert_close(m.var, torch.tensor([[28.0]], dtype=torch.float64))


@pytest.mark.parametrize("similarity", ["correlation", "neg_distance"])
def test_gradcheck_reference_window(similarity):
    f0, f1, q = _tiny_problem()
    centers = torch.tensor([[9.5, 9.5], [13.5, 5.5], [1.5, 21.5], [27.0, 0.0]], dtype=torch.float64)[None]

    def fn(a, b):
        d = _unit(sample_at_pixels(a, q, (24, 28)), -1)
        m = matching_mod.match_window_reference(d, b, centers, 0.5, 4, temperature=0.5, similarity=similarity)
        return m.xy, m.std

    assert torch.autograd.gradcheck(fn, (f0, f1), eps=1e-6, atol=1e-5)


def test_reference_window_batch_equals_loop_and_matches_explicit_sampling():
    gen = torch.Generator().manual_seed(8)
    desc = _unit(torch.randn(3, 5, 8, generator=gen, dtype=torch.float64), -1)
    fmap = torch.randn(3, 8, 12, 16, generator=gen, dtype=torch.float64)
    centers = torch.rand(3, 5, 2, generator=gen, dtype=torch.float64) * torch.tensor([63.0, 47.0])
    mb = matching_mod.match_window_reference(desc, fmap, centers, 0.25, 4, temperature=0.3)
    off = matching_mod.reference_window_offsets((12, 16), 0.25, 4, dtype=torch.float64)
    for b in range(3):
        one = matching_mod.match_window_reference(desc[b:b + 1], fmap[b:b + 1], centers[b:b + 1], 0.25, 4, 0.3)
        torch.testing.assert_close(mb.xy[b:b + 1], one.xy)
        torch.testing.assert_close(mb.var[b:b + 1], one.var)
        for i in range(5):  # the same from sample_at_pixels with zero padding written out
            pts = centers[b, i] + off  # (K, 2)
            feats = F.grid_sample(fmap[b:b + 1], ((pts + 0.5) * torch.tensor([2 / 64, 2 / 48], dtype=torch.float64)
                                                 - 1)[None, None], align_corners=False)[0, :, 0].T  # (K, C)
            p = torch.softmax(feats @ desc[b, i] / 0.3, 0)
            torch.testing.assert_close(mb.xy[b, i], (p[:, None] * pts).sum(0))


def test_matcher_window_modes():
    desc, fmap = torch.randn(1, 3, 4), torch.randn(1, 4, 16, 16)
    c = torch.full((1, 3, 2), 30.0)
    m = Matcher(window="reference", window_frac=0.25)
    assert m.window(desc, fmap, c, 4).xy.shape == (1, 3, 2)
    with pytest.raises(ValueError, match="window_frac, not by a cell count"):
        m.window(desc, fmap, c, 4, n=4)
    for kw, key in ((dict(window="box"), "window"), (dict(std_mode="px"), "std_mode"),
                    (dict(window_frac=0.0), "window_frac")):
        with pytest.raises(ValueError, match=f"model.matching.{key}"):
            Matcher(**kw)
    grid = Matcher(temperature=0.1, window_frac=0.25)  # n = window_size((16, 16), 0.25) = 4
    torch.testing.assert_close(grid.window(desc, fmap, c, 4).xy, match_window(desc, fmap, c, 4, 4, 0.1).xy)


def test_one_pass_variance_by_hand_and_against_two_pass_in_float64():
    """variance=one_pass: the authors' E[u^2] - E[u]^2 per axis in normalised units, then sqrt(clamp 1e-10) summed."""
    prob = torch.tensor([[[0.25, 0.75]]], dtype=torch.float64)
    u = torch.tensor([[-1.0, 0.5], [1.0, 0.5]], dtype=torch.float64)  # x: -1, 1; y: constant
    var = matching_mod.one_pass_axis_variance(prob, u)
    torch.testing.assert_close(var, torch.tensor([[[1 - 0.25, 0.0]]], dtype=torch.float64), rtol=0, atol=1e-15)
    assert matching_mod.reference_std(var).item() == pytest.approx(math.sqrt(0.75) + 1e-5, rel=1e-15)
    # in float64 the one-pass and two-pass stds agree (the maps of a 3x4 map of a 48x64 image, both conventions)
    torch.manual_seed(0)
    desc, fmap = torch.randn(2, 5, 8, dtype=torch.float64), torch.randn(2, 8, 3, 4, dtype=torch.float64)
    for ac in (False, True):
        one = matching_mod.match_full(desc, fmap, 16, std_mode="reference", variance="one_pass", align_corners=ac)
        two = matching_mod.match_full(desc, fmap, 16, std_mode="reference", variance="two_pass", align_corners=ac)
        torch.testing.assert_close(one.std, two.std, rtol=1e-10, atol=0)
        torch.testing.assert_close(one.xy, two.xy, rtol=0, atol=0)
    with pytest.raises(ValueError, match="one_pass"):
        matching_mod.Matcher(std_mode="total_px", variance="one_pass")
    with pytest.raises(ValueError, match="variance"):
        matching_mod.Matcher(std_mode="reference", variance="three_pass")


def test_reference_convention_cells_std_units_and_window_by_hand():
    """align_corners=True: cell j at j (W - 1) / (w - 1); the reference std's pixel is 2 / (W - 1); the reference
    window spans +-f (W - 1) / 2 pixels, sampled with align_corners=True."""
    c = cell_centers(3, 4, 16, dtype=torch.float64, align_corners=True)
    torch.testing.assert_close(c[[0, 5, 11]], torch.tensor([[0.0, 0.0], [21.0, 23.5], [63.0, 47.0]],
                                                           dtype=torch.float64))
    var_xy = torch.tensor([[[63.0 ** 2 / 4, 0.0]]], dtype=torch.float64)  # std of half the image width in x
    std = matching_mod.match_std(None, "reference", var_xy, (48, 64), align_corners=True)
    assert std.item() == pytest.approx(1.0 + 1e-5, rel=1e-14)
    off = matching_mod.reference_window_offsets((16, 16), 0.125, 4, dtype=torch.float64, align_corners=True)
    torch.testing.assert_close(off[[0, 3]], torch.tensor([[-63 / 16, -63 / 16], [63 / 16, 63 / 16]],
                                                         dtype=torch.float64))
    # a map linear in the column: the window's samples read exactly (x index) at (u + 1) (w - 1) / 2
    fmap = torch.arange(16.0, dtype=torch.float64).expand(1, 1, 16, 16).contiguous()
    desc = torch.ones(1, 1, 1, dtype=torch.float64)
    m = matching_mod.match_window_reference(desc, fmap, torch.tensor([[[21.0, 42.0]]], dtype=torch.float64), 0.125,
                                            4, std_mode="reference", variance="one_pass", align_corners=True)
    xs = [5 - 0.9375, 5 + 0.9375]  # fine indices of u = -1/3 -+ 0.125
    p = torch.softmax(torch.tensor(xs, dtype=torch.float64), 0)
    want_x = (p * torch.tensor([x * 63 / 15 for x in xs], dtype=torch.float64)).sum()
    torch.testing.assert_close(m.xy[0, 0], torch.stack([want_x, torch.tensor(42.0, dtype=torch.float64)]),
                               rtol=0, atol=1e-12)
