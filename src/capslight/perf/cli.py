"""``make bench`` / ``python -m capslight.perf [key=value ...]``: run the sections, write JSON + markdown."""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from capslight.cli_args import render_help, wants_help
from capslight.perf.config import SECTIONS, BenchConfig, resolve_config
from capslight.perf.extract import section_extract
from capslight.perf.loader import section_loader
from capslight.perf.measure import machine_info
from capslight.perf.mnn import section_mnn
from capslight.perf.precision import section_precision
from capslight.perf.queries import section_queries
from capslight.perf.report import evaluate_targets, to_markdown
from capslight.perf.steps import run_worker
from capslight.perf.train_step import section_train
from capslight.perf.worker import RESULT_TAG

__all__ = ["run_bench", "main"]


_SECTION_FNS = {"train": section_train, "precision": section_precision, "queries": section_queries,
                "extract": section_extract, "mnn": section_mnn, "loader": section_loader}


def run_bench(cfg: BenchConfig, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Run the selected sections; returns ``{"machine", "config", "rows", "targets", "errors"}`` and writes files."""
    import torch

    threads = torch.get_num_threads()
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    try:
        return _run_bench(cfg, log)
    finally:  # the caller's thread setting (a test session) is left as it was
        torch.set_num_threads(threads)


def _run_bench(cfg: BenchConfig, log: Callable[[str], None]) -> dict[str, Any]:
    import dataclasses

    import torch

    machine = machine_info(cfg.device)
    log(f"machine: {machine['device_name']} | {machine['cpu_count']} CPUs | {machine['torch_threads']} threads | "
        f"torch {machine['torch']} | device {cfg.device} | load {machine['loadavg_start']}")
    torch.manual_seed(cfg.seed)
    rows: list[dict[str, Any]] = []
    errors: dict[str, str] = {}
    t0 = time.perf_counter()
    for sec in SECTIONS:
        if sec not in cfg.sections:
            continue
        ts = time.perf_counter()
        try:
            rows += _SECTION_FNS[sec](cfg, log)
            log(f"section {sec}: {time.perf_counter() - ts:.1f}s")
        except Exception as exc:  # one broken section must not hide the others; it is reported and fails main()
            errors[sec] = f"{type(exc).__name__}: {exc}"
            log(f"section {sec} FAILED: {errors[sec]}")
    machine["loadavg_end"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    methods = sorted({r["mem_method"] for r in rows if r.get("mem_method")})
    result = {"machine": machine, "config": dataclasses.asdict(cfg), "rows": rows,
              "targets": evaluate_targets(rows), "errors": errors, "memory_method": ", ".join(methods) or None,
              "wall_s": time.perf_counter() - t0}
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = out / f"{cfg.device}-{cfg.preset}"
    stem.with_suffix(".json").write_text(json.dumps(result, indent=2) + "\n")
    md = to_markdown(result)
    stem.with_suffix(".md").write_text(md)
    log(md)
    log(f"wrote {stem}.json and {stem}.md")
    return result


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--worker"]:
        res = [run_worker(spec) for spec in json.loads(argv[1])]
        print(RESULT_TAG + json.dumps(res), flush=True)
        return 0
    if wants_help(argv):
        print(render_help(BenchConfig, "python -m capslight.perf",
                          usage='python -m capslight.perf [key=value ...]  (make bench ARGS="key=value ...")'))
        print("\nThe sections, the timing and the memory measurement: the docstring of capslight.perf, "
              "python -c 'import capslight.perf; help(capslight.perf)'")
        return 0
    try:
        cfg = resolve_config(argv)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    result = run_bench(cfg)
    return 1 if result["errors"] else 0
