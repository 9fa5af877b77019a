"""The ``mnn`` row: ``mutual_nn_match`` of ``mnn_size x mnn_size`` unit descriptors."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from capslight.perf.config import BenchConfig
from capslight.perf.measure import time_fn

__all__ = ["section_mnn"]


def section_mnn(cfg: BenchConfig, log: Callable[[str], None]) -> list[dict[str, Any]]:
    import torch
    import torch.nn.functional as F

    from capslight.features.nearest_neighbours import mutual_nn_match

    g = torch.Generator().manual_seed(cfg.seed)
    n, dim = cfg.mnn_size, 256  # the hierarchical descriptor: 128 coarse + 128 fine
    d0 = F.normalize(torch.randn(n, dim, generator=g), dim=1).to(cfg.device)
    d1 = F.normalize(torch.randn(n, dim, generator=g), dim=1).to(cfg.device)
    res = time_fn(lambda: mutual_nn_match(d0, d1), cfg.iters, cfg.warmup, cfg.device)
    log(f"mutual NN {n}x{n}: {res['median_s']:.3f}s")
    return [{"section": "mnn", "n0": n, "n1": n, "dim": dim, "mnn_s": res["median_s"]}]
