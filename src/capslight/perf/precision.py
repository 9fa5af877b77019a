"""The ``precision`` grid: fp32 / bf16 autocast x NCHW / channels_last on the backbone (forward + backward, and
the dense forward alone; time only, in-process)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from capslight.perf.config import BenchConfig, auto_precision
from capslight.perf.measure import autocast, time_fn
from capslight.perf.steps import build_net, synthetic_batch
from capslight.perf.worker import make_spec

__all__ = ["section_precision"]


def section_precision(cfg: BenchConfig, log: Callable[[str], None]) -> list[dict[str, Any]]:
    """Backbone fwd+bwd and dense forward for fp32/bf16 x NCHW/channels_last (time only, in-process)."""
    import torch

    hw, bs = cfg.sizes[0], cfg.batches[0]
    batch = synthetic_batch(bs, tuple(hw), 1, cfg.seed, cfg.device)
    both = torch.cat([batch["image0"], batch["image1"]], 0)
    rows = []
    for prec in ("fp32", "bf16"):
        for cl in (False, True):
            net = build_net(make_spec(cfg, backbone=cfg.backbones[0], channels_last=cl)).train()

            def train_fn(net=net, prec=prec):
                net.zero_grad(set_to_none=True)
                with autocast(cfg.device, prec):
                    f = net.features(both)
                sum(v.float().mean() for v in f.values()).backward()

            def fwd_fn(net=net, prec=prec):
                with torch.no_grad(), autocast(cfg.device, prec):
                    net.features(both)

            tt = time_fn(train_fn, cfg.iters, cfg.warmup, cfg.device)
            net.eval()
            tf = time_fn(fwd_fn, cfg.iters, cfg.warmup, cfg.device)
            t_train, t_fwd = tt["median_s"], tf["median_s"]
            rows.append({"section": "precision", "backbone": cfg.backbones[0], "H": hw[0], "W": hw[1],
                         "images": 2 * bs, "precision": prec, "channels_last": cl, "backbone_fwd_bwd_s": t_train,
                         "dense_fwd_s": t_fwd, "backbone_fwd_bwd_cpu_s": tt["cpu_median_s"],
                         "dense_fwd_cpu_s": tf["cpu_median_s"]})
            log(f"precision {prec} channels_last={cl}: fwd+bwd {t_train:.3f}s, fwd {t_fwd:.3f}s")
    auto = auto_precision(cfg.device)  # what precision=auto picks here (cfg.precision may have been set by hand)
    ref = rows[0]
    for r in rows:
        r["auto_picks"] = auto
        r["speedup_fwd_bwd"] = ref["backbone_fwd_bwd_s"] / r["backbone_fwd_bwd_s"]
        r["speedup_fwd"] = ref["dense_fwd_s"] / r["dense_fwd_s"]
    return rows
