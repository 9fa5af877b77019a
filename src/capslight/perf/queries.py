"""The ``queries`` rows: matching + loss at several query counts, for the real fine-window matcher with its default
``window_impl`` (``capslight``: ``auto``), forced onto each of its two paths (``dense_window``, ``lowmem_window``,
see :func:`capslight.models.matching_layer.match_window`) and for the straightforward baseline
(:func:`capslight.perf.baselines.naive_match_window`, ``(B, N, n*n, C)``): how memory scales with the queries.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from capslight.perf.config import BenchConfig
from capslight.perf.worker import make_spec, run_isolated

__all__ = ["section_queries"]


def section_queries(cfg: BenchConfig, log: Callable[[str], None]) -> list[dict[str, Any]]:
    rows = []
    hw, bs = cfg.sizes[0], cfg.batches[0]
    impls = (("capslight", "matching"), ("dense_window", "matching_dense"), ("lowmem_window", "matching_lowmem"),
             ("naive_window", "matching_naive"))
    runs = [(impl, nq) for impl, _ in impls for nq in cfg.query_scaling]
    specs = [make_spec(cfg, part=part, backbone=cfg.backbones[0], hw=hw, batch=bs, queries=nq)
             for _, part in impls for nq in cfg.query_scaling]
    # One process for the section: the peak is reset before each measurement and the previous one's buffers are
    # unmapped by then (pinned mmap threshold), so the measurements do not see each other.
    for (impl, nq), res in zip(runs, run_isolated(specs, cfg)):
        rows.append({"section": "queries", "impl": impl, "H": hw[0], "W": hw[1], "batch": bs, "queries": nq,
                     "matching_s": res["median_s"], "matching_mem_mb": res["peak_mem_mb"],
                     "mem_method": res["mem_method"]})
        mem = res["peak_mem_mb"]
        log(f"queries {impl} N={nq}: {res['median_s']:.3f}s, {'n/a' if mem is None else f'{mem:.1f} MiB'}")
    return rows
