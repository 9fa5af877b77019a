"""Losses: analytic values on a real two-view geometry, masks, re-weighting, batch vs loop, bad input."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F
from kornia.geometry.conversions import axis_angle_to_rotation_matrix

from capslight.config import TERM_NAMES, SupervisionConfig, TermsConfig
from capslight.geometry import epipolar_lines, fundamental_from_pose
from capslight.losses import TERMS, CAPSLoss, build_loss, epipolar_distance, pose_level_terms, triplet_level_term

H, W = 240, 320


def _scene(b=2, n=40, seed=0, dtype=torch.float32):
    """A batch with true matches: points in front of two cameras, projected; returns (batch, x1 true)."""
    gen = torch.Generator().manual_seed(seed)
    K = torch.tensor([[250.0, 0, 159.5], [0, 250.0, 119.5], [0, 0, 1]], dtype=torch.float64).expand(b, 3, 3)
    T = torch.eye(4, dtype=torch.float64).repeat(b, 1, 1)
    T[:, :3, :3] = axis_angle_to_rotation_matrix(0.1 * torch.randn(b, 3, generator=gen, dtype=torch.float64))
    T[:, :3, 3] = torch.tensor([0.5, 0.1, 0.05], dtype=torch.float64)
    x0 = torch.rand(b, n, 2, generator=gen, dtype=torch.float64) * torch.tensor([W - 1.0, H - 1.0])
    depth = 4 + 4 * torch.rand(b, n, 1, generator=gen, dtype=torch.float64)
    X0 = torch.cat([x0, torch.ones_like(depth)], -1) @ torch.linalg.inv(K).transpose(1, 2) * depth
    X1 = X0 @ T[:, :3, :3].transpose(1, 2) + T[:, None, :3, 3]
    x1 = X1 @ K.transpose(1, 2)
    x1 = x1[..., :2] / x1[..., 2:]
    batch = {
        "image0": torch.zeros(b, 3, H, W), "query0": x0.to(dtype), "query_mask": torch.ones(b, n, dtype=torch.bool),
        "F": fundamental_from_pose(K, K, T).to(dtype), "gt1": x1.to(dtype), "gt_mask": torch.ones(b, n, dtype=bool),
        "has_gt": torch.ones(b, dtype=torch.bool),
    }
    return batch, x1.to(dtype)


def _normals(batch):
    lines = epipolar_lines(batch["F"], batch["query0"])
    return lines[..., :2] / lines[..., :2].norm(dim=-1, keepdim=True)


def _outputs(batch, xy1, cycle_offset=None, std=None, coarse=True):
    b, n = xy1.shape[:2]
    std = torch.ones(b, n) if std is None else std
    cyc = batch["query0"] + (0 if cycle_offset is None else cycle_offset)
    out = {"xy1_f": xy1, "std1_f": std, "xy0_f_cycle": cyc, "std0_f_cycle": std}
    if coarse:
        out.update(xy1_c=xy1.clone(), std1_c=std.clone(), xy0_c_cycle=cyc.clone(), std0_c_cycle=std.clone(),
                   center1_f=xy1.detach().clone())
    return out


POSE_GT = {"epipolar": 1.0, "cycle": 0.1, "gt_l2": 1.0}


def test_term_registry_matches_the_typed_config():
    # the names of supervision.terms are the schema's fields (a misspelt term fails at compose time) and each
    # one is a registered term
    assert tuple(TERMS) == TERM_NAMES
    assert CAPSLoss().terms == {"epipolar": 1.0, "cycle": 0.1}  # the paper's default
    assert build_loss(SupervisionConfig()).terms == {"epipolar": 1.0, "cycle": 0.1}
    assert build_loss(SupervisionConfig(terms=TermsConfig(gt_l2=2.0))).terms == {"gt_l2": 2.0}


def _random_pose_inputs(b=3, n=50):
    batch, x1 = _scene(b=b, n=n, seed=11)
    gen = torch.Generator().manual_seed(12)
    out = _outputs(batch, x1 + 6 * torch.randn(x1.shape, generator=gen), torch.randn(x1.shape, generator=gen),
                   torch.rand(b, n, generator=gen) + 0.1)
    out["xy1_c"] = x1 + 20 * torch.randn(x1.shape, generator=gen)  # some windows fail the coarse mask
    out["center1_f"] = out["xy1_c"].clone()
    return batch, out


def test_default_pose_loss_is_the_papers_sum_bit_for_bit():
    """total = sum_l (1.0 * epipolar_l + 0.1 * cycle_l), with the fine level's coarse mask, computed here from the
    level functions: exactly (not approximately) what the term registry sums, so the weighted-terms design kept
    the numbers of the hand-written pose loss it replaced (checked against the old code's values too). The level
    functions normalise the 1/sigma weights per pair, hence weight_norm=pair (batch-wide: its own tests)."""
    batch, out = _random_pose_inputs()
    res = build_loss(SupervisionConfig(weight_norm="pair"))(out, batch)
    q, Fm, qm = batch["query0"], batch["F"], batch["query_mask"]
    d_c = epipolar_distance(out["center1_f"], Fm, q)
    fine_mask = qm & (d_c <= 32.0)
    want = torch.zeros(())
    for lvl, s, m in (("coarse", "c", qm), ("fine", "f", fine_mask)):
        t = pose_level_terms(out[f"xy1_{s}"], out[f"std1_{s}"], out[f"xy0_{s}_cycle"], q, Fm, m, True)
        assert torch.equal(res[f"{lvl}/epipolar"], t["epipolar"]) and torch.equal(res[f"{lvl}/cycle"], t["cycle"])
        want = want + 1.0 * (1.0 * t["epipolar"] + 0.1 * t["cycle"])
    assert torch.equal(res["total"], want)
    assert 0 < fine_mask.float().mean() < 1 and torch.equal(res["mask_fraction"], fine_mask.float().mean())
    assert {"coarse/gt_l2", "gt_l2", "triplet"}.isdisjoint(res)


def test_a_dropped_term_is_not_computed_and_the_rest_is_unchanged():
    batch, out = _random_pose_inputs()
    full = build_loss(SupervisionConfig())(out, batch)
    no_cycle = build_loss(SupervisionConfig(), drop_terms=["cycle"])(out, batch)
    assert not any(k.endswith("cycle") for k in no_cycle)
    for k in ("coarse/epipolar", "fine/epipolar", "mask_fraction"):
        assert torch.equal(no_cycle[k], full[k]), k
    torch.testing.assert_close(no_cycle["total"], full["coarse/epipolar"] + full["fine/epipolar"])


def test_terms_add_up_with_their_weights():
    batch, out = _random_pose_inputs()
    res = build_loss(SupervisionConfig(terms={"epipolar": 2.0, "gt_l2": 0.5}, coarse_weight=0.25))(out, batch)
    want = sum(w_l * (2.0 * res[f"{lvl}/epipolar"] + 0.5 * res[f"{lvl}/gt_l2"])
               for lvl, w_l in (("coarse", 0.25), ("fine", 1.0)))
    torch.testing.assert_close(res["total"], want)
    torch.testing.assert_close(res["gt_l2"], 0.25 * res["coarse/gt_l2"] + res["fine/gt_l2"])
    assert "fine/cycle" not in res


def test_zero_loss_at_the_true_matches():
    batch, x1 = _scene()
    res = build_loss(SupervisionConfig(name="pose_gt", terms=POSE_GT))(_outputs(batch, x1), batch)
    for k in ("coarse/epipolar", "fine/epipolar", "coarse/gt_l2", "fine/gt_l2", "epipolar_px_f"):
        assert res[k] < 2e-3, k
    assert res["fine/cycle"] < 1e-5 and res["total"] < 1e-2


def test_analytic_epipolar_cycle_and_reweighting():
    batch, x1 = _scene(b=1, n=4)
    offsets = torch.tensor([[1.0, 2.0, 3.0, 10.0]])
    xy1 = x1 + offsets[..., None] * _normals(batch)  # exactly `offset` pixels off the epipolar line
    cyc = torch.tensor([[[3.0, 4.0], [0.0, 1.0], [0.0, 0.0], [6.0, 8.0]]])  # cycle errors 5, 1, 0, 10
    std = torch.tensor([[1.0, 2.0, 4.0, 4.0]])
    out = _outputs(batch, xy1, cyc, std)
    uni = CAPSLoss(reweight=False, coarse_mask_px=None)(out, batch)
    torch.testing.assert_close(uni["fine/epipolar"], torch.tensor(4.0), rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(uni["fine/cycle"], torch.tensor(4.0), rtol=1e-4, atol=1e-4)
    rw = CAPSLoss({"epipolar": 1.0, "cycle": 0.1}, reweight=True, coarse_mask_px=None)(out, batch)
    w = (1 / std) / (1 / std).sum()
    torch.testing.assert_close(rw["fine/epipolar"], (w * offsets).sum(), rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(rw["fine/cycle"], (w * torch.tensor([5.0, 1.0, 0.0, 10.0])).sum(), rtol=1e-4,
                               atol=1e-4)
    want_total = 2 * (rw["fine/epipolar"] + 0.1 * rw["fine/cycle"])  # coarse == fine here, both weights 1
    torch.testing.assert_close(rw["total"], want_total)
    torch.testing.assert_close(rw["epipolar_px_f"], torch.tensor(4.0), rtol=1e-4, atol=1e-4)


def test_weights_are_detached_and_gradient_points_to_the_line():
    batch, x1 = _scene(b=1, n=3)
    nrm = _normals(batch)
    xy1 = (x1 + 5.0 * nrm).requires_grad_(True)
    std = torch.tensor([[1.0, 2.0, 3.0]], requires_grad=True)
    out = _outputs(batch, xy1, std=std, coarse=False)
    CAPSLoss({"epipolar": 1.0, "cycle": 0.0})(out, batch)["total"].backward()
    assert std.grad is None or std.grad.abs().max() == 0
    w = (1 / std.detach()) / (1 / std.detach()).sum()
    torch.testing.assert_close(xy1.grad, w[..., None] * nrm, rtol=1e-4, atol=1e-5)


def test_gradcheck_of_the_pose_loss_in_float64():
    batch, x1 = _scene(b=2, n=5, dtype=torch.float64)
    gen = torch.Generator().manual_seed(3)
    xy1 = (x1 + 3 * torch.randn(x1.shape, generator=gen, dtype=torch.float64)).requires_grad_(True)
    cyc = (batch["query0"] + torch.randn(x1.shape, generator=gen, dtype=torch.float64)).requires_grad_(True)
    std = torch.rand(2, 5, generator=gen, dtype=torch.float64) + 0.5
    loss = CAPSLoss(coarse_mask_px=None)

    def fn(a, c):
        return loss({"xy1_f": a, "std1_f": std, "xy0_f_cycle": c, "std0_f_cycle": std}, batch)["total"]

    assert torch.autograd.gradcheck(fn, (xy1, cyc), eps=1e-6, atol=1e-6)


def test_batch_equals_loop():
    batch, x1 = _scene(b=3, n=10)
    gen = torch.Generator().manual_seed(4)
    xy1 = x1 + 4 * torch.randn(x1.shape, generator=gen)
    out = _outputs(batch, xy1, torch.randn(x1.shape, generator=gen), torch.rand(3, 10, generator=gen) + 0.1)
    out["center1_f"] = out["center1_f"] + 40 * torch.randn(x1.shape, generator=gen)  # some fail the coarse mask
    # per-pair weights: the batch is then the mean of its pairs (batch-wide weights mix pairs on purpose)
    loss = build_loss(SupervisionConfig(name="pose_gt", terms=POSE_GT, weight_norm="pair"))
    full = loss(out, batch)

    def pick(d, b):
        return {k: v[b:b + 1] for k, v in d.items() if torch.is_tensor(v)}

    loop = [loss(pick(out, b), pick(batch, b)) for b in range(3)]
    for k in ("coarse/epipolar", "fine/epipolar", "fine/cycle", "coarse/gt_l2", "fine/gt_l2", "total"):
        torch.testing.assert_close(full[k], torch.stack([r[k] for r in loop]).mean(), msg=k)


def test_masked_queries_never_propagate_non_finite_values():
    batch, x1 = _scene(b=2, n=6)
    xy1 = x1.clone()
    xy1[0, 1] = float("nan")
    xy1[1, 2] = float("inf")
    xy1 = (xy1 + 2.0).requires_grad_(True)
    std = torch.ones(2, 6)
    std[1, 4] = float("nan")  # a non-finite std drops its query too
    batch["query_mask"][0, 5] = False
    batch["query0"][0, 5] = float("nan")  # padding may hold anything
    res = CAPSLoss()(_outputs(batch, xy1, std=std, coarse=False), batch)
    assert all(torch.isfinite(v) for v in res.values())
    res["total"].backward()
    assert torch.isfinite(xy1.grad).all()
    assert xy1.grad[0, 1].abs().sum() == 0 and xy1.grad[1, 2].abs().sum() == 0 and xy1.grad[1, 4].abs().sum() == 0
    # the value is the one of the finite, unmasked queries alone: the same as masking those rows explicitly
    keep = torch.ones(2, 6, dtype=torch.bool)
    keep[0, 1] = keep[1, 2] = keep[1, 4] = keep[0, 5] = False
    junk = torch.where(keep[..., None], xy1.detach(), 123.0)
    clean = dict(batch, query_mask=keep, query0=torch.where(keep[..., None], batch["query0"], 7.0))
    ref = CAPSLoss()(_outputs(clean, junk, std=torch.where(keep, std, 1.0), coarse=False), clean)
    for k in ("fine/epipolar", "fine/cycle", "total"):
        torch.testing.assert_close(res[k], ref[k], msg=k)


def test_coarse_mask_drops_far_windows_from_the_fine_loss_only():
    batch, x1 = _scene(b=1, n=4)
    nrm = _normals(batch)
    out = _outputs(batch, x1 + 2.0 * nrm)
    out["xy1_f"] = x1 + torch.tensor([[1.0, 1.0, 1.0, 9.0]])[..., None] * nrm
    out["center1_f"] = x1 + torch.tensor([[0.0, 10.0, 31.0, 50.0]])[..., None] * nrm  # last window is off
    res = CAPSLoss(reweight=False, coarse_mask_px=32.0)(out, batch)
    torch.testing.assert_close(res["fine/epipolar"], torch.tensor(1.0), rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(res["coarse/epipolar"], torch.tensor(2.0), rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(res["mask_fraction"], torch.tensor(0.75))
    off = CAPSLoss(reweight=False, coarse_mask_px=None)(out, batch)
    torch.testing.assert_close(off["fine/epipolar"], torch.tensor(3.0), rtol=1e-4, atol=1e-4)


def test_gt_l2_is_the_distance_to_the_true_match_where_known():
    batch, x1 = _scene(b=2, n=4)
    out = _outputs(batch, x1 + torch.tensor([3.0, 4.0]))
    batch["gt_mask"][0, 0] = False
    batch["gt1"][0, 0] = 1e6  # unknown gt: ignored
    batch["has_gt"][1] = False  # a pair without gt contributes nothing
    res = build_loss(SupervisionConfig(name="gt_l2", terms={"gt_l2": 2.0}, coarse_mask_px=None))(
        out, batch)
    assert set(res) >= {"coarse/gt_l2", "fine/gt_l2", "total"} and "fine/epipolar" not in res
    torch.testing.assert_close(res["fine/gt_l2"], torch.tensor(5.0))
    torch.testing.assert_close(res["total"], torch.tensor(2.0 * (5.0 + 5.0)))


def test_no_c2f_outputs_skip_the_coarse_terms():
    batch, x1 = _scene()
    res = build_loss(SupervisionConfig(name="pose_gt", terms=POSE_GT))(_outputs(batch, x1 + 1.0, coarse=False), batch)
    assert not any(k.startswith("coarse/") for k in res) and "std_c" not in res
    assert {"fine/epipolar", "fine/cycle", "fine/gt_l2", "mask_fraction", "std_f", "epipolar_px_f"} <= set(res)
    torch.testing.assert_close(res["mask_fraction"], torch.tensor(1.0))


def _basis_maps(h, w):
    """Maps whose cells are distinct unit basis vectors (distance sqrt(2) between any two cells)."""
    eye = torch.eye(h * w).reshape(h * w, h, w)[None]
    return eye, eye.clone()


def test_triplet_hinge_and_hardest_negative_mining():
    f0, f1 = _basis_maps(4, 6)  # stride 4: a 16 x 24 image, cell centres at 4 j + 1.5
    q = torch.tensor([[[5.5, 5.5], [13.5, 9.5]]])
    mask = torch.ones(1, 2, dtype=torch.bool)
    # anchor == positive, every other cell orthogonal: d_ap = 0, d_an = sqrt(2)
    for margin in (1.0, 2.0):
        got = triplet_level_term(f0, f1, q, q, mask, stride=4, margin=margin, neg_radius_px=1.0)
        torch.testing.assert_close(got, torch.tensor(max(0.0, margin - math.sqrt(2))), atol=1e-5, rtol=0)
    # a far cell identical to the first anchor is its hardest negative: hinge = margin (d_an = 0)
    f1b = f1.clone()
    f1b[0, :, 3, 5] = f0[0, :, 1, 1]
    got = triplet_level_term(f0, f1b, q, q, mask, stride=4, margin=1.0, neg_radius_px=1.0)
    torch.testing.assert_close(got, torch.tensor(0.5), atol=1e-5, rtol=0)  # (1 + 0) / 2 queries
    # ... unless it lies within the exclusion radius of the positive
    f1c = f1.clone()
    f1c[0, :, 1, 2] = f0[0, :, 1, 1]  # 4 px right of query 0's match
    got = triplet_level_term(f0, f1c, q, q, mask, stride=4, margin=1.0, neg_radius_px=5.0)
    assert got < 1e-5


def test_triplet_supervision_uses_both_levels_and_backpropagates():
    gen = torch.Generator().manual_seed(5)
    batch, x1 = _scene(b=1, n=8)
    feats0 = {"coarse": F.normalize(torch.randn(1, 8, 15, 20, generator=gen), dim=1).requires_grad_(True),
              "fine": F.normalize(torch.randn(1, 8, 60, 80, generator=gen), dim=1).requires_grad_(True)}
    feats1 = {k: F.normalize(torch.randn(v.shape, generator=gen), dim=1) for k, v in feats0.items()}
    out = _outputs(batch, x1)
    out.update(feats0=feats0, feats1=feats1)
    res = build_loss(SupervisionConfig(name="triplet", terms={"triplet": 1.0}, fine_weight=0.5))(out, batch)
    torch.testing.assert_close(res["triplet"], res["coarse/triplet"] + 0.5 * res["fine/triplet"])
    assert res["coarse/triplet"] > 0 and res["fine/triplet"] > 0
    res["total"].backward()
    assert feats0["coarse"].grad.abs().sum() > 0 and feats0["fine"].grad.abs().sum() > 0


def test_bad_input_raises_value_error_naming_the_argument():
    batch, x1 = _scene(b=2, n=5)
    loss = CAPSLoss()
    bad = dict(batch, F=batch["F"].clone())
    bad["F"][1, 0, 0] = float("nan")
    with pytest.raises(ValueError, match=r"batch\['F'\].*\[1\]"):
        loss(_outputs(batch, x1), bad)
    with pytest.raises(ValueError, match="xy1_f"):
        loss(_outputs(batch, x1[:1]), batch)
    outside = dict(batch, query0=batch["query0"].clone())
    outside["query0"][0, 0] = torch.tensor([W + 5.0, 0.0])
    with pytest.raises(ValueError, match="query0"):
        loss(_outputs(batch, x1), outside)
    with pytest.raises(ValueError, match="query_mask"):
        loss(_outputs(batch, x1), dict(batch, query_mask=torch.ones(2, 5)))
    with pytest.raises(ValueError, match="gt1"):
        build_loss(SupervisionConfig(name="gt_l2", terms={"gt_l2": 1.0}))(
            _outputs(batch, x1), {k: batch[k] for k in ("F", "query0", "query_mask")})
    with pytest.raises(ValueError, match=r"supervision\.terms\.contrastive: unknown loss term"):
        build_loss(SupervisionConfig(terms={"epipolar": 1.0, "contrastive": 1.0}))
    with pytest.raises(ValueError, match=r"supervision\.terms\.cycle=-1"):
        build_loss(SupervisionConfig(terms={"epipolar": 1.0, "cycle": -1.0}))
    with pytest.raises(ValueError, match="no loss term"):
        build_loss(SupervisionConfig(terms={"cycle": 0.1}), drop_terms=["cycle"])


def test_loss_inside_bf16_autocast_is_computed_in_float32():
    gen = torch.Generator().manual_seed(6)
    batch, x1 = _scene(b=1, n=8)
    feats = {"coarse": F.normalize(torch.randn(1, 8, 15, 20, generator=gen), dim=1),
             "fine": F.normalize(torch.randn(1, 8, 60, 80, generator=gen), dim=1)}
    out = _outputs(batch, x1 + 3.0)
    out.update(feats0=feats, feats1={k: v.flip(-1) for k, v in feats.items()})
    loss = build_loss(SupervisionConfig(name="triplet", terms={"triplet": 1.0}))
    ref = loss(out, batch)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        got = loss(out, batch)
    for k in ("triplet", "epipolar_px_f", "total"):
        assert got[k].dtype == torch.float32
        torch.testing.assert_close(got[k], ref[k], msg=k)


# ------------------------------------------------------------------------------------------------------------------
# Switches toward the authors' implementation (items 6-11 of docs/reference-differences.md). Hand-computed
# values on a real two-view geometry: a prediction ``x1 + d * normal`` is exactly ``d`` pixels off the epipolar line.
# The image is 320 x 240: shorter side S = 240, so the reference masks' thresholds are 0.5 S = 120 (epipolar),
# 0.025 S = 6 (cycle) and fine_mask_frac S = 30 (fine level, on the coarse expectation).

def _offset_outputs(batch, x1, d_c, d_f, cyc_err, std=None):
    """Coarse/fine predictions ``d_c``/``d_f`` px off the epipolar lines, cycle errors ``cyc_err`` px (along x)."""
    nrm = _normals(batch)
    t = lambda v: torch.as_tensor(v, dtype=x1.dtype)[..., None]  # noqa: E731
    cyc = batch["query0"] + t(cyc_err) * torch.tensor([1.0, 0.0], dtype=x1.dtype)
    std = torch.ones(x1.shape[:2], dtype=x1.dtype) if std is None else std
    return {"xy1_c": x1 + t(d_c) * nrm, "std1_c": std.clone(), "xy0_c_cycle": cyc.clone(), "std0_c_cycle": std.clone(),
            "center1_f": (x1 + t(d_c) * nrm).detach(), "xy1_f": x1 + t(d_f) * nrm, "std1_f": std.clone(),
            "xy0_f_cycle": cyc.clone(), "std0_f_cycle": std.clone()}


def test_reference_masks_by_hand():
    batch, x1 = _scene(b=1, n=4, dtype=torch.float64)
    out = _offset_outputs(batch, x1, d_c=[[1.0, 5.0, 29.0, 130.0]], d_f=[[2.0, 7.0, 3.0, 4.0]],
                          cyc_err=[[1.0, 2.0, 3.0, 4.0]])
    res = CAPSLoss(reweight=False, masks="reference", fine_mask_frac=0.125)(out, batch)
    # coarse epipolar: d_c < 120 keeps 1, 5, 29; coarse cycle: d_c < 6 keeps the first two (errors 1, 2)
    torch.testing.assert_close(res["coarse/epipolar"], torch.tensor(35.0 / 3, dtype=torch.float64))
    torch.testing.assert_close(res["coarse/cycle"], torch.tensor(1.5, dtype=torch.float64))
    # fine epipolar: d_f < 120 and d_c < 30 keeps the first three (2, 7, 3); fine cycle: d_f < 6 drops the 7 px one
    torch.testing.assert_close(res["fine/epipolar"], torch.tensor(4.0, dtype=torch.float64))
    torch.testing.assert_close(res["fine/cycle"], torch.tensor(8.0 / 3, dtype=torch.float64))
    torch.testing.assert_close(res["mask_fraction"], torch.tensor(0.75))
    # the fine mask scales with the window fraction: 0.25 * 240 = 60 px lets nothing more in, 0.1 * 240 = 24 drops 29
    narrow = CAPSLoss(reweight=False, masks="reference", fine_mask_frac=0.1)(out, batch)
    torch.testing.assert_close(narrow["fine/epipolar"], torch.tensor(4.5, dtype=torch.float64))
    # capslight's masks: coarse unmasked; the fine mask on the window centre (center1_f = coarse here), 32 px
    cl = CAPSLoss(reweight=False)(out, batch)
    torch.testing.assert_close(cl["coarse/epipolar"], torch.tensor(165.0 / 4, dtype=torch.float64))
    torch.testing.assert_close(cl["coarse/cycle"], torch.tensor(2.5, dtype=torch.float64))
    torch.testing.assert_close(cl["fine/cycle"], torch.tensor(2.0, dtype=torch.float64))


def test_reference_masks_without_the_coarse_level_and_without_an_image_size():
    batch, x1 = _scene(b=1, n=3, dtype=torch.float64)
    out = _offset_outputs(batch, x1, d_c=[[0.0] * 3], d_f=[[2.0, 100.0, 125.0]], cyc_err=[[1.0, 2.0, 3.0]])
    fine_only = {k: v for k, v in out.items() if k.endswith("_f") or k.endswith("f_cycle")}
    res = CAPSLoss(reweight=False, masks="reference")(fine_only, batch)
    torch.testing.assert_close(res["fine/epipolar"], torch.tensor(51.0, dtype=torch.float64))  # 125 > 120 out
    torch.testing.assert_close(res["fine/cycle"], torch.tensor(1.0, dtype=torch.float64))  # only d_f < 6
    with pytest.raises(ValueError, match=r"batch\['image0'\]"):
        CAPSLoss(masks="reference")(fine_only, {k: v for k, v in batch.items() if k != "image0"})


def test_cycle_max_px_zeroes_long_cycles_in_value_and_gradient():
    batch, x1 = _scene(b=1, n=4, dtype=torch.float64)
    out = _offset_outputs(batch, x1, d_c=[[0.0] * 4], d_f=[[0.0] * 4], cyc_err=[[5.0, 39.5, 40.0, 100.0]])
    cyc = out["xy0_f_cycle"].requires_grad_(True)
    res = CAPSLoss(reweight=False, cycle_max_px=40.0)(out, batch)
    # the weights are not renormalised: (5 + 39.5 + 0 + 0) / 4
    torch.testing.assert_close(res["fine/cycle"], torch.tensor(44.5 / 4, dtype=torch.float64))
    res["fine/cycle"].backward()
    assert cyc.grad[0, 2:].abs().max() == 0 and cyc.grad[0, :2].abs().sum(-1).min() > 0
    torch.testing.assert_close(cyc.grad[0, 0], torch.tensor([0.25, 0.0], dtype=torch.float64))
    off = CAPSLoss(reweight=False)(out, batch)
    torch.testing.assert_close(off["fine/cycle"], torch.tensor(184.5 / 4, dtype=torch.float64))


def test_reference_cycle_weights_are_one_over_sigma_times_sigma_cycle():
    batch, x1 = _scene(b=1, n=4, dtype=torch.float64)
    std = torch.tensor([[1.0, 2.0, 4.0, 4.0]], dtype=torch.float64)
    out = _offset_outputs(batch, x1, d_c=[[1.0, 2.0, 3.0, 10.0]], d_f=[[1.0, 2.0, 3.0, 10.0]],
                          cyc_err=[[5.0, 1.0, 0.0, 10.0]], std=std)
    out["std0_f_cycle"] = torch.tensor([[2.0, 1.0, 1.0, 0.5]], dtype=torch.float64)  # sigma sigma_cycle: 2, 2, 4, 2
    res = CAPSLoss(coarse_mask_px=None, cycle_weights="reference")(out, batch)
    torch.testing.assert_close(res["fine/cycle"], torch.tensor((2.5 + 0.5 + 0 + 5) / 1.75, dtype=torch.float64))
    # the epipolar term keeps 1/sigma: (1 + 1 + 0.75 + 2.5) / (1 + 0.5 + 0.25 + 0.25)
    torch.testing.assert_close(res["fine/epipolar"], torch.tensor(5.25 / 2, dtype=torch.float64))
    del out["std0_f_cycle"]
    with pytest.raises(ValueError, match="std0_f_cycle"):
        CAPSLoss(cycle_weights="reference")(out, batch)


def test_batch_weight_normalisation_by_hand():
    batch, x1 = _scene(b=2, n=2, dtype=torch.float64)
    std = torch.tensor([[1.0, 1.0], [2.0, 2.0]], dtype=torch.float64)
    d = [[1.0, 3.0], [5.0, 7.0]]
    out = _offset_outputs(batch, x1, d_c=d, d_f=d, cyc_err=[[0.0, 0.0], [0.0, 0.0]], std=std)
    pair = CAPSLoss(coarse_mask_px=None, weight_norm="pair")(out, batch)
    torch.testing.assert_close(pair["fine/epipolar"], torch.tensor(4.0, dtype=torch.float64))  # mean(2, 6)
    got = CAPSLoss(coarse_mask_px=None, weight_norm="batch")(out, batch)
    # 1/sigma over the batch: (1 + 3 + 0.5 * 5 + 0.5 * 7) / 3, times the authors' 1 / (1 + 1e-8)
    # (the scene's points lie on their lines to ~1e-10 px: rtol 1e-9 still sees the eps)
    torch.testing.assert_close(got["fine/epipolar"], torch.tensor(10.0 / 3 / (1 + 1e-8), dtype=torch.float64),
                               rtol=1e-9, atol=0)
    # a masked query leaves the batch's normalisation: the 7 px one fails the fine (coarse-centre) mask
    out["center1_f"] = out["center1_f"] + torch.tensor([[0.0, 0.0], [0.0, 40.0]],
                                                       dtype=torch.float64)[..., None] * _normals(batch)
    masked = CAPSLoss(coarse_mask_px=32.0, weight_norm="batch")(out, batch)
    want = (1 + 3 + 0.5 * 5) / 2.5 * (2.5 / 4) / (2.5 / 4 + 1e-8 * 0.75)  # sum(u d) / sum(u), with the eps
    torch.testing.assert_close(masked["fine/epipolar"], torch.tensor(want, dtype=torch.float64), rtol=1e-9, atol=0)
    # one pair: the batch normalisation is the pair's, up to the eps
    one = {k: v[1:] for k, v in out.items()}
    b1 = {k: v[1:] for k, v in batch.items()}
    by_batch = CAPSLoss(coarse_mask_px=None, weight_norm="batch")(one, b1)["fine/epipolar"]
    by_pair = CAPSLoss(coarse_mask_px=None, weight_norm="pair")(one, b1)["fine/epipolar"]
    torch.testing.assert_close(by_batch, by_pair, rtol=1e-7, atol=0)


def test_std_floor_sets_the_largest_weight():
    batch, x1 = _scene(b=1, n=2, dtype=torch.float64)
    std = torch.tensor([[1e-6, 1.0]], dtype=torch.float64)
    out = _offset_outputs(batch, x1, d_c=[[1.0, 3.0]], d_f=[[1.0, 3.0]], cyc_err=[[0.0, 0.0]], std=std)
    for floor, u0 in ((1e-3, 1e3), (1e-10, 1e6)):
        res = CAPSLoss(coarse_mask_px=None, std_floor=floor)(out, batch)
        torch.testing.assert_close(res["fine/epipolar"], torch.tensor((u0 * 1 + 3) / (u0 + 1), dtype=torch.float64))
    assert CAPSLoss().switches.std_floor == 1e-3  # capslight's default


def test_scale_by_image_side_divides_every_pixel_term_by_the_longer_side():
    batch, x1 = _scene(b=1, n=4, dtype=torch.float64)
    out = _offset_outputs(batch, x1, d_c=[[1.0, 2.0, 3.0, 10.0]], d_f=[[1.0, 2.0, 3.0, 10.0]],
                          cyc_err=[[5.0, 1.0, 0.0, 10.0]])
    sup = dict(reweight=False, coarse_mask_px=None, terms=POSE_GT)
    res = CAPSLoss(**sup, scale_by_image_side=True)(out, batch)
    torch.testing.assert_close(res["fine/epipolar"], torch.tensor(4.0 / 320, dtype=torch.float64))
    torch.testing.assert_close(res["fine/cycle"], torch.tensor(4.0 / 320, dtype=torch.float64))
    plain = CAPSLoss(**sup)(out, batch)
    torch.testing.assert_close(res["fine/gt_l2"], plain["fine/gt_l2"] / 320)
    torch.testing.assert_close(res["total"], plain["total"] / 320)


ALL_REFERENCE = dict(masks="reference", cycle_max_px=40.0, cycle_weights="reference", weight_norm="batch",
                     std_floor=1e-10, scale_by_image_side=True)


def test_gradcheck_of_the_reference_pose_loss_in_float64():
    batch, x1 = _scene(b=2, n=6, dtype=torch.float64)
    gen = torch.Generator().manual_seed(7)
    r = lambda *s: torch.randn(*s, generator=gen, dtype=torch.float64)  # noqa: E731
    xy1_c = x1 + 3 * r(x1.shape)
    xy1_f = (x1 + 2 * r(x1.shape)).requires_grad_(True)
    cyc_f = (batch["query0"] + r(x1.shape)).requires_grad_(True)
    cyc_c = (batch["query0"] + 2 * r(x1.shape)).requires_grad_(True)
    std = torch.rand(2, 6, generator=gen, dtype=torch.float64) + 0.5
    loss = CAPSLoss(**ALL_REFERENCE)

    def fn(a, c, cc):
        out = {"xy1_f": a, "std1_f": std, "xy0_f_cycle": c, "std0_f_cycle": std * 0.7, "xy1_c": xy1_c,
               "std1_c": std + 1, "xy0_c_cycle": cc, "std0_c_cycle": std + 2, "center1_f": xy1_c.detach()}
        return loss(out, batch)["total"]

    assert torch.autograd.gradcheck(fn, (xy1_f, cyc_f, cyc_c), eps=1e-6, atol=1e-8)


def test_reference_switches_batch_equals_loop_where_normalised_per_pair():
    batch, x1 = _scene(b=3, n=12)
    gen = torch.Generator().manual_seed(8)
    out = _outputs(batch, x1 + 4 * torch.randn(x1.shape, generator=gen), 6 * torch.randn(x1.shape, generator=gen),
                   torch.rand(3, 12, generator=gen) + 0.1)
    out["xy1_c"] = x1 + 12 * torch.randn(x1.shape, generator=gen)  # every pair keeps some coarse cycles (< 6 px)
    out["std0_f_cycle"] = torch.rand(3, 12, generator=gen) + 0.2
    per_pair = dict(ALL_REFERENCE, weight_norm="pair")
    loss = CAPSLoss(**per_pair)
    full = loss(out, batch)

    def pick(d, b):
        return {k: v[b:b + 1] for k, v in d.items() if torch.is_tensor(v)}

    loop = [loss(pick(out, b), pick(batch, b)) for b in range(3)]
    for k in ("coarse/epipolar", "fine/epipolar", "coarse/cycle", "fine/cycle", "total"):
        torch.testing.assert_close(full[k], torch.stack([r[k] for r in loop]).mean(), msg=k)
    # batch normalisation = one flat weighted mean over every query of the batch, written as a loop
    assert 0 < full["coarse/cycle"] and all(r["coarse/cycle"] > 0 for r in loop)
    # batch normalisation = one weighted mean over every query of the batch, written as a loop over the queries
    out["xy1_c"][0, :3] += 200 * _normals(batch)[0, :3]  # 200 px off: out of the coarse epipolar mask (120 px)
    bl = CAPSLoss(**ALL_REFERENCE)(out, batch)
    num = den = sum_u = 0.0
    for b in range(3):
        d = epipolar_distance(out["xy1_c"][b:b + 1], batch["F"][b:b + 1], batch["query0"][b:b + 1])[0]
        for i in range(12):
            u = 1.0 / float(out["std1_c"][b, i])
            sum_u += u
            if d[i] < 120.0:
                num, den = num + u * float(d[i]), den + u
    # w_i = u_i / mean(u) on the mask, then w / (mean(w) + 1e-8), the mean of w d over the 36 queries
    want = (num / sum_u) / (den / sum_u + 1e-8) / 320
    torch.testing.assert_close(bl["coarse/epipolar"], torch.tensor(want), rtol=1e-5, atol=0)


def test_switches_come_from_the_config_and_bad_values_name_the_key():
    loss = build_loss(SupervisionConfig(masks="reference", cycle_max_px=40.0, cycle_weights="reference",
                                        weight_norm="batch", std_floor=1e-10, scale_by_image_side=True,
                                        fine_mask_frac=0.25))
    assert loss.switches.masks == "reference" and loss.switches.fine_mask_frac == 0.25
    assert loss.switches.cycle_max_px == 40.0 and loss.switches.std_floor == 1e-10
    assert "weight_norm=batch" in repr(loss) and "masks" not in repr(CAPSLoss())
    for kw, needle in ((dict(masks="authors"), "supervision.masks"), (dict(weight_norm="pairs"), "weight_norm"),
                       (dict(cycle_weights="x"), "cycle_weights"), (dict(std_floor=0.0), "std_floor"),
                       (dict(cycle_max_px=-1.0), "cycle_max_px"), (dict(fine_mask_frac=2.0), "fine_mask_frac")):
        with pytest.raises(ValueError, match=needle):
            CAPSLoss(**kw)


def test_norm_guard_reference_is_the_plain_norm_and_clamped_normal():
    from capslight.losses.epipolar import cycle_distance

    d = torch.tensor([[[3.0, 4.0], [0.0, 0.0]]], dtype=torch.float64, requires_grad=True)
    ref = cycle_distance(d, torch.zeros_like(d), "reference")
    torch.testing.assert_close(ref, torch.tensor([[5.0, 0.0]], dtype=torch.float64), rtol=0, atol=0)
    ref.sum().backward()
    torch.testing.assert_close(d.grad, torch.tensor([[[0.6, 0.8], [0.0, 0.0]]], dtype=torch.float64))
    smooth = cycle_distance(d.detach(), torch.zeros_like(d), "smooth")
    assert smooth[0, 1].item() == pytest.approx(1e-6) and smooth[0, 0].item() == pytest.approx(5.0, rel=1e-13)
    fm = torch.tensor([[[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 1.0]]], dtype=torch.float64)
    q = torch.tensor([[[5.0, 7.0]]], dtype=torch.float64)
    xy1 = torch.tensor([[[9.0, 10.5]]], dtype=torch.float64)
    assert epipolar_distance(xy1, fm, q, "reference").item() == 2.5  # line y = 8
    with pytest.raises(ValueError, match="norm_guard"):
        CAPSLoss(norm_guard="clamp")
    assert CAPSLoss.from_config({"norm_guard": "reference"}).switches.norm_guard == "reference"
