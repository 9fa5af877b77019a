"""One measurement per spec, on CPU in a fresh interpreter (``python -m capslight.perf --worker SPECS``, which
calls :func:`capslight.perf.steps.run_worker`).

On CPU, where torch has no allocation counter (and ``tracemalloc`` does not see torch's allocations), every memory
row runs in a **fresh subprocess** with glibc's mmap threshold pinned to 64 KiB (``MALLOC_MMAP_THRESHOLD_``, so
every tensor buffer is its own mapping, returned to the OS when freed, and the resident set follows the live
tensors); :class:`~capslight.perf.measure.PeakMemory` resets and reads the peak resident set around the measured
region.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

from capslight.perf.config import BenchConfig
from capslight.perf.steps import run_worker

__all__ = ["RESULT_TAG", "run_isolated", "make_spec"]

RESULT_TAG = "CAPSLIGHT_BENCH_RESULT "


def run_isolated(specs: list[dict[str, Any]], cfg: BenchConfig) -> list[dict[str, Any]]:
    """:func:`~capslight.perf.steps.run_worker` of each spec, in order: in one fresh interpreter on CPU, in-process
    on CUDA.

    One process per configuration (the parts of a training step, or the query counts of one implementation): the
    peak is reset before each measured region, and with the pinned mmap threshold the buffers of the previous
    measurement are back with the OS by then.
    """
    if cfg.device == "cuda" or not cfg.isolate:
        results = [run_worker(s) for s in specs]
        if cfg.device == "cpu":
            for r in results:
                r["peak_mem_mb"], r["mem_method"] = None, "not measured (isolate=false)"
        return results
    env = dict(os.environ)
    env["MALLOC_MMAP_THRESHOLD_"] = "65536"  # every tensor buffer its own mapping: RSS follows live tensors
    if cfg.threads:
        env["OMP_NUM_THREADS"] = str(cfg.threads)
    src = str(Path(__file__).resolve().parents[2])  # .../src: this file is src/capslight/perf/worker.py
    env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    cmd = [sys.executable, "-m", "capslight.perf", "--worker", json.dumps(specs)]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    for line in proc.stdout.splitlines()[::-1]:
        if line.startswith(RESULT_TAG):
            return json.loads(line[len(RESULT_TAG):])
    raise RuntimeError(f"benchmark worker failed (exit {proc.returncode}) on {specs}:\n{proc.stderr[-3000:]}")


def make_spec(cfg: BenchConfig, **kw) -> dict[str, Any]:
    base = dict(kind="train", device=cfg.device, precision=cfg.precision, channels_last=cfg.channels_last,
                coarse_stride=cfg.coarse_stride, layer3_blocks=cfg.layer3_blocks, compile=cfg.compile,
                iters=cfg.iters, warmup=cfg.warmup,
                seed=cfg.seed, threads=cfg.threads)
    return {**base, **kw}
