"""A small CAPSNet overfits one synthetic pose pair: a random-texture plane seen by two cameras.

Image 1 is image 0 warped by the plane-induced homography ``H = K (R - t n^T / d) K^-1`` of a real relative pose
(plane ``n^T X = d`` in camera 0), so ``F`` from the pose and the true matches ``H x0`` are consistent.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import torch

from capslight.config import SupervisionConfig, TermsConfig
from capslight.geometry import fundamental_from_pose
from capslight.losses import build_loss
from capslight.losses.epipolar import epipolar_distance
from capslight.models import CAPSNet


def plane_pair(h: int = 96, w: int = 128, n: int = 200, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    img = np.zeros((h, w, 3), np.float32)
    for s in (2, 4, 8, 16):  # multi-scale texture: structure at every level of the network
        small = rng.standard_normal((h // s + 2, w // s + 2, 3)).astype(np.float32)
        img += cv2.resize(small, (w + 2 * s, h + 2 * s), interpolation=cv2.INTER_CUBIC)[s:s + h, s:s + w]
    img = (img - img.mean()) / img.std()
    f = 0.9 * w
    K = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1]])
    R = cv2.Rodrigues(np.array([0.05, math.radians(8), 0.02]))[0]
    t, d, normal = np.array([0.6, 0.15, 0.1]), 4.0, np.array([0.0, 0.0, 1.0])
    Hm = K @ (R - np.outer(t, normal) / d) @ np.linalg.inv(K)
    # cv2 and capslight share the pixel-centre convention (pixel (0, 0) is centred at (0, 0)).
    img1 = cv2.warpPerspective(img, Hm, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    q = rng.uniform([0, 0], [w - 1, h - 1], size=(4 * n, 2))
    g = np.c_[q, np.ones(len(q))] @ Hm.T
    g = g[:, :2] / g[:, 2:]
    inside = (g[:, 0] > 2) & (g[:, 0] < w - 3) & (g[:, 1] > 2) & (g[:, 1] < h - 3)
    q, g = q[inside][:n], g[inside][:n]
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t

    def tt(a):
        return torch.tensor(np.asarray(a), dtype=torch.float32)

    Kt = tt(K)[None]
    return {
        "image0": tt(img).permute(2, 0, 1)[None], "image1": tt(img1).permute(2, 0, 1)[None],
        "query0": tt(q)[None], "query_mask": torch.ones(1, len(q), dtype=torch.bool), "gt1": tt(g)[None],
        "gt_mask": torch.ones(1, len(q), dtype=torch.bool), "has_gt": torch.ones(1, dtype=torch.bool),
        "F": fundamental_from_pose(Kt, Kt, tt(T)[None]),
    }


def _fit(batch, net, sup, steps, lr=1e-3):
    loss_fn = build_loss(sup)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    history = []
    for _ in range(steps):
        res = loss_fn(net(batch["image0"], batch["image1"], batch["query0"]), batch)
        history.append({k: float(v.detach()) for k, v in res.items()})
        opt.zero_grad()
        res["total"].backward()
        opt.step()
    with torch.no_grad():
        out = net(batch["image0"], batch["image1"], batch["query0"])
        res = loss_fn(out, batch)
    history.append({k: float(v.detach()) for k, v in res.items()})
    return history, out


def test_the_synthetic_pair_is_consistent():
    b = plane_pair()
    assert epipolar_distance(b["gt1"], b["F"], b["query0"]).max() < 0.05  # true matches lie on their lines
    assert b["query0"].shape[1] == 200


def test_tiny_net_overfits_one_pose_pair():
    batch = plane_pair()
    # window_frac 1/3 on the 24x32 fine map gives the paper's 8-cell window (two coarse cells wide, as at
    # 240x320 with 1/8); the default 1/8 would give a 3-cell window narrower than one coarse cell here.
    net = CAPSNet(coarse_dim=32, fine_dim=32, window_frac=1 / 3, channels_last=False)
    hist, out = _fit(batch, net, SupervisionConfig(), steps=30)
    first, last = hist[0], hist[-1]
    for key in ("coarse/epipolar", "fine/epipolar", "epipolar_px_f"):
        assert last[key] < 0.1 * first[key], (key, first[key], last[key])
    # the predictions approach the true matches too (epipolar + cycle; the data has no gt in the loss). The median:
    # with the default cycle (model.matching.cycle=reference: the fine cycle's window sits on the query) a few
    # queries still slide along their epipolar lines after 30 steps, which a mean would weigh as much as the rest.
    gt_err = (out["xy1_f"] - batch["gt1"]).norm(dim=-1).median()
    gt_err0 = 30.0  # a random net predicts near the image centre: tens of pixels off
    assert gt_err < gt_err0 / 6


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["no_c2f", "gt_l2", "triplet"])
def test_variants_overfit_one_pair(variant):
    batch = plane_pair()
    kw = {"coarse_to_fine": False} if variant == "no_c2f" else {}
    net = CAPSNet(coarse_dim=32, fine_dim=32, window_frac=1 / 3, channels_last=False, **kw)
    sup = {"no_c2f": SupervisionConfig(),
           "gt_l2": SupervisionConfig(name="gt_l2", terms=TermsConfig(gt_l2=1.0)),
           "triplet": SupervisionConfig(name="triplet", terms=TermsConfig(triplet=1.0), reweight=False)}[variant]
    hist, out = _fit(batch, net, sup, steps=40)
    key = {"no_c2f": "fine/epipolar", "gt_l2": "fine/gt_l2", "triplet": "triplet"}[variant]
    assert hist[-1][key] < 0.2 * hist[0][key], (key, hist[0][key], hist[-1][key])
