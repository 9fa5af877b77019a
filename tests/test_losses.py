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
    the numbers of the hand-written pose loss it replaced (checked against the old code's values too)."""
    batch, out = _random_pose_inputs()
    res = build_loss(SupervisionConfig())(out, batch)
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
    loss = build_loss(SupervisionConfig(name="pose_gt", terms=POSE_GT))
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
