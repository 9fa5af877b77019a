"""Timing and peak-memory measurement, and the description of the machine that goes with every result.

Timing: ``warmup`` calls discarded, then the median of ``iters``; on CUDA every timed region is bracketed by
``torch.cuda.synchronize()``. Peak memory: :class:`PeakMemory` (and :func:`capslight.perf.worker.run_isolated`
for why CPU memory rows run in a fresh subprocess).
"""

from __future__ import annotations

import contextlib
import os
import platform
import re
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["machine_info", "sync", "time_fn", "time_interleaved", "autocast", "PeakMemory"]


def machine_info(device: str) -> dict[str, Any]:
    """CPU model, threads, torch version, device name and load average (other processes skew CPU timings)."""
    import torch

    cpu = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        m = re.search(r"^model name\s*:\s*(.+)$", Path("/proc/cpuinfo").read_text(), re.M)
        if m:
            cpu = m.group(1).strip()
    info: dict[str, Any] = {
        "cpu": cpu,
        "cpu_count": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "torch": torch.__version__,
        "python": platform.python_version(),
        "device": device,
        "device_name": torch.cuda.get_device_name() if device == "cuda" else cpu,
        "loadavg_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }
    return info


def sync(device: str) -> None:
    if device == "cuda":
        import torch

        torch.cuda.synchronize()


def time_fn(fn: Callable[[], Any], iters: int, warmup: int, device: str) -> dict[str, Any]:
    """Run ``fn`` ``warmup`` times (discarded) then ``iters`` times.

    Returns ``{"median_s", "times_s", "cpu_median_s"}``: wall-clock seconds, and the process CPU time (all
    threads) per call, which other processes competing for the cores inflate much less than the wall clock.
    Each timed call is bracketed by a device synchronisation (CUDA kernels are asynchronous).
    """
    for _ in range(warmup):
        fn()
    sync(device)
    times, cpu = [], []
    for _ in range(iters):
        sync(device)
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        sync(device)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return {"median_s": statistics.median(times), "times_s": times, "cpu_median_s": statistics.median(cpu)}


def time_interleaved(fns: dict[str, Callable[[], Any]], iters: int, warmup: int, device: str) -> dict[str, float]:
    """Median wall seconds of each of ``fns``, called round-robin so that a ratio of two of them sees the same
    background load (on a shared machine, timing one after the other can put them in different load phases)."""
    for _ in range(warmup):
        for fn in fns.values():
            fn()
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(iters):
        for k, fn in fns.items():
            sync(device)
            t0 = time.perf_counter()
            fn()
            sync(device)
            times[k].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in times.items()}


def autocast(device: str, precision: str):
    import torch

    return torch.autocast(device_type=device, dtype=torch.bfloat16, enabled=precision == "bf16")


class PeakMemory:
    """Peak memory (MiB) of a code region above what was in use when it started; see the module docstring."""

    def __init__(self, device: str):
        self.device, self.method, self.peak_mb = device, None, None
        # VmHWM-reset only: how far the file-backed resident set fell inside the region (MiB). The kernel may reclaim
        # the process's file pages (mapped libraries) meanwhile; the peak then under-reads by up to this much.
        self.rss_file_drop_mb = 0.0

    @staticmethod
    def _status_kb(key: str) -> int:
        m = re.search(rf"^{key}:\s+(\d+) kB", Path("/proc/self/status").read_text(), re.M)
        if m is None:
            raise OSError(f"/proc/self/status has no {key}")
        return int(m.group(1))

    def __enter__(self):
        import torch

        if self.device == "cuda":
            torch.cuda.synchronize()
            torch.cuda.reset_peak_memory_stats()
            self._base = torch.cuda.memory_allocated()
            self.method = "cuda.max_memory_allocated"
            return self
        import gc
        import resource

        gc.collect()
        try:
            Path("/proc/self/clear_refs").write_text("5")  # reset VmHWM to the current RSS (Linux >= 4.0)
            self._base = self._status_kb("VmRSS")
            self._file_base = self._status_kb("RssFile")
            self.method = "VmHWM-reset"
        except OSError:
            self._base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
            self.method = "ru_maxrss-delta"
        return self

    def __exit__(self, *exc):
        import torch

        if self.device == "cuda":
            torch.cuda.synchronize()
            self.peak_mb = (torch.cuda.max_memory_allocated() - self._base) / 2**20
        elif self.method == "VmHWM-reset":
            self.peak_mb = max(0, self._status_kb("VmHWM") - self._base) / 1024
            self.rss_file_drop_mb = max(0, self._file_base - self._status_kb("RssFile")) / 1024
        else:
            import resource

            self.peak_mb = max(0, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - self._base) / 1024
        return False
