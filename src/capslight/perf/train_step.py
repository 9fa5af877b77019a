"""The ``train`` rows: a whole training step (forward, loss, backward, Adam) and its two parts measured apart: the
backbone (``CAPSNet.features`` of both images, forward + backward) and the matching layer + loss
(``CAPSNet.forward_from_features`` on precomputed maps + the loss, forward + backward); each measured by
:func:`capslight.perf.steps.worker_train` in a fresh process (:func:`capslight.perf.worker.run_isolated`).

Every row is measured at each of ``train_precisions`` (fp32 and bf16 unless told), side by side, whichever one
``precision=auto`` trains in here (``auto`` column), so that a regression in either precision shows on any machine.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from capslight.perf.config import BenchConfig, auto_precision
from capslight.perf.worker import make_spec, run_isolated

__all__ = ["section_train"]


def section_train(cfg: BenchConfig, log: Callable[[str], None]) -> list[dict[str, Any]]:
    rows = []
    auto = auto_precision(cfg.device)
    for bb in cfg.backbones:
        for hw in cfg.sizes:
            for bs in cfg.batches:
                for prec in cfg.train_precisions:
                    rows.append(_train_row(cfg, log, bb, hw, bs, prec, auto))
    return rows


def _train_row(cfg: BenchConfig, log: Callable[[str], None], bb: str, hw: list[int], bs: int, prec: str,
               auto: str) -> dict[str, Any]:
    r: dict[str, Any] = {"section": "train", "backbone": bb, "H": hw[0], "W": hw[1], "batch": bs,
                         "queries": cfg.num_queries, "precision": prec, "auto": prec == auto,
                         "channels_last": cfg.channels_last}
    parts = ("step", "backbone", "matching")
    specs = [make_spec(cfg, part=p, backbone=bb, hw=hw, batch=bs, queries=cfg.num_queries, precision=prec)
             for p in parts]
    for part, res in zip(parts, run_isolated(specs, cfg)):
        r[f"{part}_s"] = res["median_s"]
        r[f"{part}_cpu_s"] = res["cpu_median_s"]
        r[f"{part}_mem_mb"] = res["peak_mem_mb"]
        r["mem_method"] = res["mem_method"]
        if "finite" in res:
            r["finite_params"] = res["finite"]
    r["matching_frac"] = r["matching_s"] / r["step_s"]
    r["matching_frac_cpu"] = r["matching_cpu_s"] / r["step_cpu_s"]
    log(f"train {bb} {hw[1]}x{hw[0]} b{bs} {prec}{' (auto)' if r['auto'] else ''}: step {r['step_s']:.3f}s, "
        f"backbone {r['backbone_s']:.3f}s, matching+loss {r['matching_s']:.3f}s ({100 * r['matching_frac']:.1f}%)")
    return r
