"""One measured training-step part (``worker_train``), in the process that runs it: the network, the loss and a
synthetic batch with the shapes of a real one (timing does not depend on the pixels)."""

from __future__ import annotations

import math
from typing import Any

from capslight.perf.baselines import NaiveWindowMatcher
from capslight.perf.measure import PeakMemory, autocast, time_fn

__all__ = ["synthetic_batch", "build_net", "build_loss_fn", "worker_train", "run_worker"]


def synthetic_batch(batch: int, hw: tuple[int, int], num_queries: int, seed: int = 0, device: str = "cpu"):
    """A training batch with the keys and shapes of ``docs/contracts.md`` and a valid two-view geometry.

    Random images (``(B, 3, H, W)`` standard normal, i.e. ImageNet-normalised noise), pinhole intrinsics with a
    focal length of 0.8 W, a relative pose of a few degrees and a sideways baseline, ``F`` from
    :func:`capslight.geometry.fundamental_from_pose`, ``N`` uniform queries. ``gt1`` is the query itself
    (``gt_mask`` True), enough for the shapes of the ground-truth losses.
    """
    import torch
    from kornia.geometry.conversions import axis_angle_to_rotation_matrix

    from capslight.geometry import fundamental_from_pose

    h, w = hw
    g = torch.Generator().manual_seed(seed)
    K = torch.tensor([[0.8 * w, 0.0, (w - 1) / 2], [0.0, 0.8 * w, (h - 1) / 2], [0.0, 0.0, 1.0]])
    K = K.expand(batch, 3, 3).clone()
    aa = (torch.rand(batch, 3, generator=g) - 0.5) * math.radians(10.0)
    T = torch.eye(4).repeat(batch, 1, 1)
    T[:, :3, :3] = axis_angle_to_rotation_matrix(aa)
    T[:, :3, 3] = torch.tensor([0.3, 0.0, 0.05]) + 0.05 * torch.randn(batch, 3, generator=g)
    q = torch.rand(batch, num_queries, 2, generator=g) * torch.tensor([w - 1.0, h - 1.0])
    b = {
        "image0": torch.randn(batch, 3, h, w, generator=g),
        "image1": torch.randn(batch, 3, h, w, generator=g),
        "K0": K, "K1": K.clone(), "T_0to1": T, "F": fundamental_from_pose(K, K, T),
        "query0": q, "query_mask": torch.ones(batch, num_queries, dtype=torch.bool),
        "gt1": q.clone(), "gt_mask": torch.ones(batch, num_queries, dtype=torch.bool),
        "has_gt": torch.ones(batch, dtype=torch.bool),
    }
    b = {k: v.to(device) for k, v in b.items()}
    b["scene"] = ["synthetic"] * batch
    b["pair_id"] = [f"synthetic:{i}" for i in range(batch)]
    return b


def build_net(spec: dict[str, Any]):
    import torch

    from capslight.config import ModelConfig
    from capslight.models.caps_net import CAPSNet

    mcfg = ModelConfig()
    mcfg.backbone.name = spec["backbone"]
    mcfg.channels_last = bool(spec.get("channels_last", True))
    mcfg.coarse_stride = int(spec.get("coarse_stride", mcfg.coarse_stride))
    mcfg.backbone.layer3_blocks = spec.get("layer3_blocks", mcfg.backbone.layer3_blocks)
    torch.manual_seed(int(spec.get("seed", 0)))
    net = CAPSNet.from_config(mcfg).to(spec["device"])
    if spec.get("compile"):
        net.net = torch.compile(net.net)
    return net


def build_loss_fn():
    from capslight.config import SupervisionConfig
    from capslight.losses import build_loss

    return build_loss(SupervisionConfig())


def worker_train(spec: dict[str, Any]) -> dict[str, Any]:
    """One ``train`` measurement: ``part`` = step | backbone | matching | matching_{naive,dense,lowmem}."""
    import torch

    dev, prec, part = spec["device"], spec["precision"], spec["part"]
    hw = tuple(spec["hw"])
    net = build_net(spec).train()
    loss_fn = build_loss_fn()
    batch = synthetic_batch(spec["batch"], hw, spec["queries"], spec.get("seed", 0), dev)
    iters, warmup = spec["iters"], spec["warmup"]
    if part == "step":
        opt = torch.optim.Adam(net.parameters(), lr=1e-4)

        def fn():
            opt.zero_grad(set_to_none=True)
            with autocast(dev, prec):
                out = net(batch["image0"], batch["image1"], batch["query0"])
                total = loss_fn(out, batch)["total"]
            total.backward()
            opt.step()
    elif part == "backbone":
        both = torch.cat([batch["image0"], batch["image1"]], 0)
        with torch.no_grad(), autocast(dev, prec):
            shapes = {k: v.shape for k, v in net.features(both).items()}
        g = torch.Generator(device=dev).manual_seed(1)
        grads = {k: torch.randn(s, generator=g, device=dev) for k, s in shapes.items()}

        def fn():
            net.zero_grad(set_to_none=True)
            with autocast(dev, prec):
                feats = net.features(both)
            keys = sorted(feats)
            torch.autograd.backward([feats[k] for k in keys], [grads[k] for k in keys])
    elif part in ("matching", "matching_naive", "matching_dense", "matching_lowmem"):
        # CAPSNet.forward_from_features on precomputed maps (leaves of the graph): what is timed is the matching
        # layer and the loss, forward and backward, down to the feature maps.
        with torch.no_grad(), autocast(dev, prec):
            f0, f1 = net.pair_features(batch["image0"], batch["image1"])
        leaves = [{k: v.detach().clone().requires_grad_(True) for k, v in f.items()} for f in (f0, f1)]
        if part == "matching_naive":
            net.matcher = NaiveWindowMatcher.like(net.matcher)
        elif part in ("matching_dense", "matching_lowmem"):
            net.matcher.window_impl = part.removeprefix("matching_")  # "matching": the configured default (auto)

        def fn():
            for f in leaves:
                for v in f.values():
                    v.grad = None
            with autocast(dev, prec):
                out = net.forward_from_features(leaves[0], leaves[1], batch["query0"])
                total = loss_fn(out, batch)["total"]
            total.backward()
    else:
        raise ValueError(f"unknown train part {part!r}")
    # Warm-up outside the memory region: one-time costs (oneDNN primitive creation, kernel code paged in from
    # libtorch, Adam's state) are not part of a step's peak; at least one warm-up so that this holds.
    for _ in range(max(1, warmup)):
        fn()
    with PeakMemory(dev) as mem:
        timing = time_fn(fn, iters, 0, dev)
    res = {**timing, "peak_mem_mb": mem.peak_mb, "mem_method": mem.method}
    if part == "step":  # the weights stay finite after the timed steps (bf16 or fp32)
        res["finite"] = bool(all(torch.isfinite(p).all() for p in net.parameters()))
    return res


def run_worker(spec: dict[str, Any]) -> dict[str, Any]:
    """Run one measurement described by ``spec`` in this process (``spec["kind"]``: ``train``)."""
    import torch

    torch.set_grad_enabled(True)
    if spec.get("threads"):
        torch.set_num_threads(int(spec["threads"]))
    if spec["kind"] == "train":
        return worker_train(spec)
    raise ValueError(f"unknown worker kind {spec['kind']!r}")
