"""Speed and memory benchmarks of capslight: ``make bench`` / ``python -m capslight.bench [key=value ...]``.

Writes ``<out>/<device>-<preset>.json`` and ``.md`` (default ``out=experiments/bench``) and prints the table with
the machine it ran on. Sections (``sections=[train,precision,queries,extract,mnn,loader]``):

* ``train`` - per backbone x image size x batch: a whole training step (forward, loss, backward, Adam) and its two
  parts measured separately: the backbone (``CAPSNet.features`` of both images, forward + backward) and the
  matching layer + loss (``CAPSNet.forward`` on precomputed feature maps + ``build_loss``, forward + backward);
* ``precision`` - fp32 / bf16 autocast x NCHW / channels_last on the backbone (forward + backward, and the dense
  forward alone);
* ``queries`` - matching + loss at several query counts, for the real fine-window matcher with its default
  ``window_impl`` (``capslight``: ``auto``), forced onto each of its two paths (``dense_window``,
  ``lowmem_window``, see :func:`capslight.models.matching.match_window`) and for a straightforward reference that
  samples every window cell's descriptor (``(B, N, n*n, C)``, see :func:`naive_match_window`); shows how memory
  scales with the number of queries;
* ``extract`` - one image at ``extract_size`` with ``num_keypoints`` SIFT keypoints: SIFT detection, the dense
  forward, descriptors at the keypoints, and ``CAPS.extract`` end to end (images/s);
* ``mnn`` - ``mutual_nn_match`` of ``mnn_size x mnn_size`` descriptors;
* ``loader`` - the training data loader's pairs/s with 0 and 2 workers.

Timing: ``warmup`` iterations are run and discarded, then the median of ``iters``; on CUDA every timed region is
bracketed by ``torch.cuda.synchronize()``. Inputs of ``train``/``precision``/``queries`` are synthetic tensors
with the shapes of a real batch (timing does not depend on the pixels); ``extract`` uses a real photograph.

Peak memory: on CUDA ``torch.cuda.max_memory_allocated`` minus what was allocated before the measured region. On
CPU, where torch has no allocation counter (and ``tracemalloc`` does not see torch's allocations), every memory
row runs in a **fresh subprocess** with glibc's mmap threshold pinned to 64 KiB (``MALLOC_MMAP_THRESHOLD_``, so
every tensor buffer is its own mapping, returned to the OS when freed, and the resident set follows the live
tensors); the peak resident set (``VmHWM``) is reset to the current one right before the measured region
(``/proc/self/clear_refs``) and read afterwards: the reported value is peak RSS minus the RSS before the
region. Where ``clear_refs`` is not writable, the ``ru_maxrss`` high-water mark is used instead (an upper bound
of the baseline, so the delta can only be under-estimated; the row says which method was used).

Presets: ``quick`` (ResNet-18, 320x240, batch 2, few iterations; the default on a CPU), ``full`` (ResNet-18 and
ResNet-50, 320x240 and 640x480, batch 2 and 6; the default on CUDA), ``minimal`` (tiny sizes, one iteration: the
smoke test). Any preset value can be overridden, e.g. ``python -m capslight.bench preset=full backbones=[resnet18]
iters=3``; ``--quick`` / ``--full`` are shorthands.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from capslight.models.matching import Matcher, match_window, window_size
from capslight.models.matching import WindowCorrelation as _WindowCorrelation  # noqa: F401 (tests use it)

__all__ = [
    "BenchConfig",
    "PRESETS",
    "SECTIONS",
    "resolve_config",
    "machine_info",
    "synthetic_batch",
    "time_fn",
    "naive_match_window",
    "lowmem_match_window",
    "run_worker",
    "run_bench",
    "evaluate_targets",
    "to_markdown",
    "main",
]

SECTIONS = ("train", "precision", "queries", "extract", "mnn", "loader")
_RESULT_TAG = "CAPSLIGHT_BENCH_RESULT "


@dataclass
class BenchConfig:
    """Options of ``python -m capslight.bench``; ``None`` fields take the preset's value."""

    preset: str = "auto"  # auto (quick on CPU, full on CUDA) | quick | full | minimal
    device: str = "auto"  # auto | cpu | cuda
    precision: str = "auto"  # auto (bf16) | bf16 | fp32: autocast dtype of the train/extract rows
    channels_last: bool = True  # memory format of the backbone in the train/extract rows
    compile: bool = False  # torch.compile the backbone (CUDA; very slow to compile on a CPU)
    backbones: list[str] | None = None
    sizes: list[list[int]] | None = None  # [[H, W], ...]
    batches: list[int] | None = None
    num_queries: int | None = None
    query_scaling: list[int] | None = None  # query counts of the `queries` section
    iters: int | None = None
    warmup: int | None = None
    extract_size: list[int] | None = None  # [H, W]
    num_keypoints: int | None = None
    mnn_size: int | None = None
    loader_pairs: int | None = None  # pairs read per loader measurement
    loader_workers: list[int] | None = None
    loader_batch: int | None = None
    data_root: str | None = None  # shards for the loader; default data/synth, or a tiny one rendered to a temp dir
    sections: list[str] = field(default_factory=lambda: list(SECTIONS))
    out: str = "experiments/bench"
    isolate: bool = True  # CPU: one fresh subprocess per memory row (False: in-process, memory not measured)
    # torch intra-op threads (None: torch's default, one per core). On a machine whose cores are busy with other
    # processes, OpenMP barriers wait for descheduled threads and 2 threads can be ~10x slower than 1.
    threads: int | None = None
    seed: int = 0


PRESETS: dict[str, dict[str, Any]] = {
    "quick": dict(backbones=["resnet18"], sizes=[[240, 320]], batches=[2], num_queries=500,
                  query_scaling=[500, 1000, 2000], iters=5, warmup=1, extract_size=[480, 640], num_keypoints=2000,
                  mnn_size=4000, loader_pairs=24, loader_workers=[0, 2], loader_batch=2),
    "full": dict(backbones=["resnet18", "resnet50"], sizes=[[240, 320], [480, 640]], batches=[2, 6],
                 num_queries=500, query_scaling=[500, 1000, 2000], iters=10, warmup=2, extract_size=[480, 640],
                 num_keypoints=2000, mnn_size=4000, loader_pairs=96, loader_workers=[0, 2], loader_batch=6),
    "minimal": dict(backbones=["resnet18"], sizes=[[64, 96]], batches=[1], num_queries=16, query_scaling=[16, 32],
                    iters=1, warmup=0, extract_size=[64, 96], num_keypoints=64, mnn_size=256, loader_pairs=2,
                    loader_workers=[0, 2], loader_batch=1),
}


# ------------------------------------------------------------------------------------------------ configuration
def resolve_config(argv: list[str]) -> BenchConfig:
    """Parse ``key=value`` overrides (and ``--quick`` / ``--full``) into a :class:`BenchConfig` with presets filled.

    Raises:
        ValueError: an unknown key, a value of the wrong type, an unknown preset/section/precision.
    """
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    dotlist = []
    for a in argv:
        if a in ("--quick", "--full", "--minimal"):
            dotlist.append(f"preset={a[2:]}")
        elif "=" in a:
            dotlist.append(a.lstrip("-"))
        else:
            raise ValueError(f"argument {a!r}: expected key=value (keys: {list(BenchConfig.__dataclass_fields__)})")
    try:
        cfg = OmegaConf.merge(OmegaConf.structured(BenchConfig), OmegaConf.from_dotlist(dotlist))
        c: BenchConfig = OmegaConf.to_object(cfg)  # type: ignore[assignment]
    except OmegaConfBaseException as exc:
        raise ValueError(f"bad benchmark option: {exc}") from exc
    if c.device == "auto":
        import torch

        c.device = "cuda" if torch.cuda.is_available() else "cpu"
    if c.device not in ("cpu", "cuda"):
        raise ValueError(f"device={c.device!r} is not auto|cpu|cuda")
    if c.device == "cuda":
        import torch

        if not torch.cuda.is_available():
            raise ValueError("device=cuda but torch.cuda.is_available() is False")
    if c.preset == "auto":
        c.preset = "full" if c.device == "cuda" else "quick"
    if c.preset not in PRESETS:
        raise ValueError(f"preset={c.preset!r} is not one of {('auto', *PRESETS)}")
    for k, v in PRESETS[c.preset].items():
        if getattr(c, k) is None:
            setattr(c, k, v)
    if c.precision == "auto":
        c.precision = "bf16"
    if c.precision not in ("bf16", "fp32"):
        raise ValueError(f"precision={c.precision!r} is not auto|bf16|fp32")
    bad = [s for s in c.sections if s not in SECTIONS]
    if bad:
        raise ValueError(f"sections: unknown {bad} (known: {SECTIONS})")
    for name in ("iters",):
        if getattr(c, name) < 1:
            raise ValueError(f"{name}={getattr(c, name)} must be >= 1")
    if c.threads is not None and c.threads < 1:
        raise ValueError(f"threads={c.threads} must be >= 1 (or null: torch's default)")
    if c.warmup < 0:
        raise ValueError(f"warmup={c.warmup} must be >= 0")
    for hw in [*c.sizes, c.extract_size]:
        if len(hw) != 2 or min(hw) < 32 or hw[0] % 16 or hw[1] % 16:
            raise ValueError(f"image size {hw} must be [H, W], multiples of 16, at least 32")
    return c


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


# --------------------------------------------------------------------------------------------------- helpers
def _sync(device: str) -> None:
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
    _sync(device)
    times, cpu = [], []
    for _ in range(iters):
        _sync(device)
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        _sync(device)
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
            _sync(device)
            t0 = time.perf_counter()
            fn()
            _sync(device)
            times[k].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in times.items()}


def _autocast(device: str, precision: str):
    import torch

    return torch.autocast(device_type=device, dtype=torch.bfloat16, enabled=precision == "bf16")


class _PeakMemory:
    """Peak memory (MiB) of a code region above what was in use when it started; see the module docstring."""

    def __init__(self, device: str):
        self.device, self.method, self.peak_mb = device, None, None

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
        else:
            import resource

            self.peak_mb = max(0, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - self._base) / 1024
        return False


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


def naive_match_window(desc0, fmap1, center_xy, n: int, stride: int, temperature: float = 1.0,
                       similarity: str = "correlation"):
    """Reference "straightforward" fine-window matcher, for the memory comparison only.

    Samples the descriptor of every cell of every query's ``n x n`` window with ``grid_sample``, materialising a
    ``(B, C, N, n*n)`` tensor (and its gradient), then correlates. Same window placement and same outputs as
    :func:`capslight.models.matching.match_window` (correlation only).

    Args:
        desc0: ``(B, N, C)``; fmap1: ``(B, C, h, w)``; center_xy: ``(B, N, 2)`` pixels.
    """
    import torch
    import torch.nn.functional as F

    from capslight.geometry import ALIGN_CORNERS, pixel_to_normalized
    from capslight.models.matching import MatchResult, softmax_expectation, window_cells, window_origin

    if similarity != "correlation":
        raise ValueError(f"naive_match_window supports similarity='correlation' only; got {similarity!r}")
    h, w = fmap1.shape[-2:]
    origin = window_origin(center_xy, n, (h, w), stride)
    _, coords = window_cells(origin, n, w, stride)  # (B, N, n*n, 2) pixel centres
    # Cell centres are exact in float32; normalise them in the map's dtype so that float64 stays float64.
    grid = pixel_to_normalized(coords.to(fmap1.dtype), (h * stride, w * stride))
    win = F.grid_sample(fmap1, grid, mode="bilinear", align_corners=ALIGN_CORNERS)  # (B, C, N, n*n)
    scores = torch.einsum("bnc,bcnk->bnk", desc0.to(win.dtype), win)
    prob, mean, var = softmax_expectation(scores, coords, temperature)
    with torch.no_grad():
        pmax, imax = prob.max(-1)
        peak = coords.gather(-2, imax[..., None, None].expand(*imax.shape, 1, 2)).squeeze(-2).to(mean.dtype)
    return MatchResult(xy=mean, var=var, std=torch.sqrt(var.clamp_min(1e-12)), peak_xy=peak, peak_prob=pmax)


class NaiveWindowMatcher(Matcher):
    """A :class:`~capslight.models.matching.Matcher` whose grid window is :func:`naive_match_window`."""

    @classmethod
    def like(cls, m: Matcher) -> NaiveWindowMatcher:
        return cls(m.similarity, m.temperature, m.window_impl, m.window_dense_max_elems, std_mode=m.std_mode,
                   window=m.window_mode, window_frac=m.window_frac)

    def window(self, desc0, fmap1, center_xy, stride: int, n: int | None = None):
        if self.window_mode != "grid" or self.std_mode != "total_px":
            raise ValueError("the naive window covers window='grid', std_mode='total_px' only")
        n = window_size(tuple(fmap1.shape[-2:]), self.window_frac) if n is None else n
        return naive_match_window(desc0, fmap1, center_xy, n, stride, self.temperature, self.similarity)


def lowmem_match_window(desc0, fmap1, center_xy, n: int, stride: int, temperature: float = 1.0,
                        similarity: str = "correlation", chunk_elems: int = 2**22):
    """:func:`capslight.models.matching.match_window` forced onto its low-memory path (``impl="lowmem"``)."""
    return match_window(desc0, fmap1, center_xy, n, stride, temperature, similarity, impl="lowmem",
                        chunk_elems=chunk_elems)


# ---------------------------------------------------------------------------------------------------- workers
def _build_net(spec: dict[str, Any]):
    import torch

    from capslight.config import ModelConfig
    from capslight.models.caps_net import CAPSNet

    mcfg = ModelConfig()
    mcfg.backbone.name = spec["backbone"]
    mcfg.channels_last = bool(spec.get("channels_last", True))
    torch.manual_seed(int(spec.get("seed", 0)))
    net = CAPSNet.from_config(mcfg).to(spec["device"])
    if spec.get("compile"):
        net.net = torch.compile(net.net)
    return net


def _build_loss():
    from capslight.config import SupervisionConfig
    from capslight.losses import build_loss

    return build_loss(SupervisionConfig())


def _worker_train(spec: dict[str, Any]) -> dict[str, Any]:
    """One ``train`` measurement: ``part`` = step | backbone | matching | matching_{naive,dense,lowmem}."""
    import torch

    dev, prec, part = spec["device"], spec["precision"], spec["part"]
    hw = tuple(spec["hw"])
    net = _build_net(spec).train()
    loss_fn = _build_loss()
    batch = synthetic_batch(spec["batch"], hw, spec["queries"], spec.get("seed", 0), dev)
    iters, warmup = spec["iters"], spec["warmup"]
    if part == "step":
        opt = torch.optim.Adam(net.parameters(), lr=1e-4)

        def fn():
            opt.zero_grad(set_to_none=True)
            with _autocast(dev, prec):
                out = net(batch["image0"], batch["image1"], batch["query0"])
                total = loss_fn(out, batch)["total"]
            total.backward()
            opt.step()
    elif part == "backbone":
        both = torch.cat([batch["image0"], batch["image1"]], 0)
        with torch.no_grad(), _autocast(dev, prec):
            shapes = {k: v.shape for k, v in net.features(both).items()}
        g = torch.Generator(device=dev).manual_seed(1)
        grads = {k: torch.randn(s, generator=g, device=dev) for k, s in shapes.items()}

        def fn():
            net.zero_grad(set_to_none=True)
            with _autocast(dev, prec):
                feats = net.features(both)
            keys = sorted(feats)
            torch.autograd.backward([feats[k] for k in keys], [grads[k] for k in keys])
    elif part in ("matching", "matching_naive", "matching_dense", "matching_lowmem"):
        # CAPSNet.forward_from_features on precomputed maps (leaves of the graph): what is timed is the matching
        # layer and the loss, forward and backward, down to the feature maps.
        with torch.no_grad(), _autocast(dev, prec):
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
            with _autocast(dev, prec):
                out = net.forward_from_features(leaves[0], leaves[1], batch["query0"])
                total = loss_fn(out, batch)["total"]
            total.backward()
    else:
        raise ValueError(f"unknown train part {part!r}")
    # Warm-up outside the memory region: one-time costs (oneDNN primitive creation, kernel code paged in from
    # libtorch, Adam's state) are not part of a step's peak; at least one warm-up so that this holds.
    for _ in range(max(1, warmup)):
        fn()
    with _PeakMemory(dev) as mem:
        timing = time_fn(fn, iters, 0, dev)
    res = {**timing, "peak_mem_mb": mem.peak_mb, "mem_method": mem.method}
    if part == "step" and prec == "bf16":
        res["finite"] = bool(all(torch.isfinite(p).all() for p in net.parameters()))
    return res


def run_worker(spec: dict[str, Any]) -> dict[str, Any]:
    """Run one measurement described by ``spec`` in this process (``spec["kind"]``: ``train``)."""
    import torch

    torch.set_grad_enabled(True)
    if spec.get("threads"):
        torch.set_num_threads(int(spec["threads"]))
    if spec["kind"] == "train":
        return _worker_train(spec)
    raise ValueError(f"unknown worker kind {spec['kind']!r}")


def _run_isolated(specs: list[dict[str, Any]], cfg: BenchConfig) -> list[dict[str, Any]]:
    """``run_worker`` of each spec, in order, in one fresh interpreter on CPU; in-process on CUDA.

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
    src = str(Path(__file__).resolve().parents[1])
    env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    cmd = [sys.executable, "-m", "capslight.bench", "--worker", json.dumps(specs)]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    for line in proc.stdout.splitlines()[::-1]:
        if line.startswith(_RESULT_TAG):
            return json.loads(line[len(_RESULT_TAG):])
    raise RuntimeError(f"benchmark worker failed (exit {proc.returncode}) on {specs}:\n{proc.stderr[-3000:]}")


# --------------------------------------------------------------------------------------------------- sections
def _spec(cfg: BenchConfig, **kw) -> dict[str, Any]:
    base = dict(kind="train", device=cfg.device, precision=cfg.precision, channels_last=cfg.channels_last,
                compile=cfg.compile, iters=cfg.iters, warmup=cfg.warmup, seed=cfg.seed, threads=cfg.threads)
    return {**base, **kw}


def section_train(cfg: BenchConfig, log: Callable[[str], None]) -> list[dict[str, Any]]:
    rows = []
    for bb in cfg.backbones:
        for hw in cfg.sizes:
            for bs in cfg.batches:
                r: dict[str, Any] = {"section": "train", "backbone": bb, "H": hw[0], "W": hw[1], "batch": bs,
                                     "queries": cfg.num_queries, "precision": cfg.precision,
                                     "channels_last": cfg.channels_last}
                parts = ("step", "backbone", "matching")
                specs = [_spec(cfg, part=p, backbone=bb, hw=hw, batch=bs, queries=cfg.num_queries) for p in parts]
                for part, res in zip(parts, _run_isolated(specs, cfg)):
                    r[f"{part}_s"] = res["median_s"]
                    r[f"{part}_cpu_s"] = res["cpu_median_s"]
                    r[f"{part}_mem_mb"] = res["peak_mem_mb"]
                    r["mem_method"] = res["mem_method"]
                    if "finite" in res:
                        r["finite_params"] = res["finite"]
                r["matching_frac"] = r["matching_s"] / r["step_s"]
                r["matching_frac_cpu"] = r["matching_cpu_s"] / r["step_cpu_s"]
                log(f"train {bb} {hw[1]}x{hw[0]} b{bs}: step {r['step_s']:.3f}s, backbone {r['backbone_s']:.3f}s, "
                    f"matching+loss {r['matching_s']:.3f}s ({100 * r['matching_frac']:.1f}%)")
                rows.append(r)
    return rows


def section_precision(cfg: BenchConfig, log: Callable[[str], None]) -> list[dict[str, Any]]:
    """Backbone fwd+bwd and dense forward for fp32/bf16 x NCHW/channels_last (time only, in-process)."""
    import torch

    hw, bs = cfg.sizes[0], cfg.batches[0]
    batch = synthetic_batch(bs, tuple(hw), 1, cfg.seed, cfg.device)
    both = torch.cat([batch["image0"], batch["image1"]], 0)
    rows = []
    for prec in ("fp32", "bf16"):
        for cl in (False, True):
            net = _build_net(_spec(cfg, backbone=cfg.backbones[0], channels_last=cl)).train()

            def train_fn(net=net, prec=prec):
                net.zero_grad(set_to_none=True)
                with _autocast(cfg.device, prec):
                    f = net.features(both)
                sum(v.float().mean() for v in f.values()).backward()

            def fwd_fn(net=net, prec=prec):
                with torch.no_grad(), _autocast(cfg.device, prec):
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
    ref = rows[0]
    for r in rows:
        r["speedup_fwd_bwd"] = ref["backbone_fwd_bwd_s"] / r["backbone_fwd_bwd_s"]
        r["speedup_fwd"] = ref["dense_fwd_s"] / r["dense_fwd_s"]
    return rows


def section_queries(cfg: BenchConfig, log: Callable[[str], None]) -> list[dict[str, Any]]:
    rows = []
    hw, bs = cfg.sizes[0], cfg.batches[0]
    impls = (("capslight", "matching"), ("dense_window", "matching_dense"), ("lowmem_window", "matching_lowmem"),
             ("naive_window", "matching_naive"))
    runs = [(impl, nq) for impl, _ in impls for nq in cfg.query_scaling]
    specs = [_spec(cfg, part=part, backbone=cfg.backbones[0], hw=hw, batch=bs, queries=nq)
             for _, part in impls for nq in cfg.query_scaling]
    # One process for the section: the peak is reset before each measurement and the previous one's buffers are
    # unmapped by then (pinned mmap threshold), so the measurements do not see each other.
    for (impl, nq), res in zip(runs, _run_isolated(specs, cfg)):
        rows.append({"section": "queries", "impl": impl, "H": hw[0], "W": hw[1], "batch": bs, "queries": nq,
                     "matching_s": res["median_s"], "matching_mem_mb": res["peak_mem_mb"],
                     "mem_method": res["mem_method"]})
        mem = res["peak_mem_mb"]
        log(f"queries {impl} N={nq}: {res['median_s']:.3f}s, {'n/a' if mem is None else f'{mem:.1f} MiB'}")
    return rows


def _photo(hw: tuple[int, int]):
    """A real photograph (scikit-image's astronaut) resized to ``hw``, uint8 RGB ``(H, W, 3)``."""
    import cv2
    from skimage import data as skdata

    return cv2.resize(skdata.astronaut(), (hw[1], hw[0]), interpolation=cv2.INTER_AREA)


def section_extract(cfg: BenchConfig, log: Callable[[str], None]) -> list[dict[str, Any]]:
    import numpy as np
    import torch

    from capslight.data.transforms import normalize
    from capslight.keypoints import detect_keypoints

    hw = tuple(cfg.extract_size)
    img = _photo(hw)
    net = _build_net(_spec(cfg, backbone=cfg.backbones[0])).eval()
    x = torch.from_numpy(img).permute(2, 0, 1).float().div(255)
    x = normalize(x)[None]
    x = x.to(cfg.device)
    it, wu, dev, prec = cfg.iters, cfg.warmup, cfg.device, cfg.precision
    det = detect_keypoints(img, "sift", cfg.num_keypoints)
    kp = det[0] if isinstance(det, tuple) else det
    kp = np.asarray(kp, np.float32)
    if len(kp) < cfg.num_keypoints:  # a small image has fewer SIFT points: top up with random ones
        rng = np.random.default_rng(cfg.seed)
        extra = rng.uniform(0, 1, (cfg.num_keypoints - len(kp), 2)) * np.array([hw[1] - 1, hw[0] - 1])
        kp = np.concatenate([kp, extra.astype(np.float32)])
    xy = torch.from_numpy(kp[: cfg.num_keypoints])[None].to(dev)

    def sift():
        detect_keypoints(img, "sift", cfg.num_keypoints)

    def fwd():
        with torch.no_grad(), _autocast(dev, prec):
            return net.features(x)

    def fwd_describe():
        with torch.no_grad(), _autocast(dev, prec):
            return net.describe(net.features(x), xy, hw)

    feats = fwd()

    def describe():
        with torch.no_grad(), _autocast(dev, prec):
            return net.describe(feats, xy, hw)

    from capslight.features.caps import CAPS

    caps = CAPS(net, device=dev)
    kp_np = kp[: cfg.num_keypoints]

    def api_given():
        with _autocast(dev, prec):
            caps.extract(img, keypoints=kp_np)

    def api_sift():
        with _autocast(dev, prec):
            caps.extract(img, keypoints="sift", max_keypoints=cfg.num_keypoints)

    t = time_interleaved({"sift": sift, "fwd": fwd, "fwd_describe": fwd_describe, "describe": describe,
                          "api_given": api_given, "api_sift": api_sift}, it, wu, dev)
    row = {"section": "extract", "backbone": cfg.backbones[0], "H": hw[0], "W": hw[1],
           "keypoints": int(xy.shape[1]), "precision": prec, "sift_s": t["sift"], "dense_fwd_s": t["fwd"],
           "describe_s": t["describe"], "fwd_describe_s": t["fwd_describe"],
           # the cost of descriptors at keypoints relative to the forward, from the separately timed parts (robust
           # to load) and end to end (forward + describe in one call; CAPS.extract with given keypoints)
           "describe_over_fwd": 1.0 + t["describe"] / t["fwd"], "extract_over_fwd": t["fwd_describe"] / t["fwd"],
           "api_given_kp_s": t["api_given"], "api_sift_s": t["api_sift"], "api_over_fwd": t["api_given"] / t["fwd"],
           "images_per_s": 1.0 / t["api_sift"]}
    log(f"extract {hw[1]}x{hw[0]} {row['keypoints']} kp: SIFT {t['sift']:.3f}s, dense fwd {t['fwd']:.3f}s, "
        f"describe {t['describe']:.3f}s, fwd+describe {t['fwd_describe']:.3f}s (x{row['extract_over_fwd']:.3f}), "
        f"{row['images_per_s']:.2f} images/s")
    return [row]


def section_mnn(cfg: BenchConfig, log: Callable[[str], None]) -> list[dict[str, Any]]:
    import torch
    import torch.nn.functional as F

    from capslight.features.matching import mutual_nn_match

    g = torch.Generator().manual_seed(cfg.seed)
    n, dim = cfg.mnn_size, 256  # the hierarchical descriptor: 128 coarse + 128 fine
    d0 = F.normalize(torch.randn(n, dim, generator=g), dim=1).to(cfg.device)
    d1 = F.normalize(torch.randn(n, dim, generator=g), dim=1).to(cfg.device)
    res = time_fn(lambda: mutual_nn_match(d0, d1), cfg.iters, cfg.warmup, cfg.device)
    log(f"mutual NN {n}x{n}: {res['median_s']:.3f}s")
    return [{"section": "mnn", "n0": n, "n1": n, "dim": dim, "mnn_s": res["median_s"]}]


def _loader_root(cfg: BenchConfig, tmp: Path, log: Callable[[str], None]) -> Path:
    root = Path(cfg.data_root or "data/synth")
    if list(root.glob("train/*.h5")):
        return root
    from capslight.data.synth import build_synth_dataset

    root = tmp / "synth"
    hw = cfg.sizes[0]
    n = max(cfg.loader_pairs, 2 * cfg.loader_batch)
    log(f"loader: no shards under {cfg.data_root or 'data/synth'}; rendering {n} pairs to {root}")
    build_synth_dataset(root, splits={"train": n}, image_size=tuple(hw), pairs_per_shard=n, progress=False,
                        num_keypoints=max(64, cfg.num_queries))
    return root


def section_loader(cfg: BenchConfig, log: Callable[[str], None]) -> list[dict[str, Any]]:
    """``capslight.data.bench.loader_throughput`` (decode, resize, queries, depth ground truth, jitter, collate)."""
    from capslight.data.bench import loader_throughput

    rows = []
    n_batches = max(1, math.ceil(cfg.loader_pairs / cfg.loader_batch))
    warmup = max(1, cfg.warmup)  # worker start-up is not throughput
    with tempfile.TemporaryDirectory(prefix="capslight-bench-") as tmp:
        root = _loader_root(cfg, Path(tmp), log)
        for workers in cfg.loader_workers:
            pps = loader_throughput(str(root / "train" / "*.h5"), workers=workers, n_batches=n_batches,
                                    batch_size=cfg.loader_batch, image_size=tuple(cfg.sizes[0]),
                                    num_queries=cfg.num_queries, warmup=warmup)
            rows.append({"section": "loader", "workers": workers, "batch": cfg.loader_batch, "H": cfg.sizes[0][0],
                         "W": cfg.sizes[0][1], "queries": cfg.num_queries, "batches": n_batches,
                         "pairs_per_s": float(pps), "root": str(root)})
            log(f"loader workers={workers}: {pps:.2f} pairs/s")
    return rows


_SECTION_FNS = {"train": section_train, "precision": section_precision, "queries": section_queries,
                "extract": section_extract, "mnn": section_mnn, "loader": section_loader}


# ---------------------------------------------------------------------------------------------------- targets
def evaluate_targets(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The performance targets of the project, each ``{"target", "value", "met"}`` (``met`` None: not measured)."""
    out = []
    train = [r for r in rows if r["section"] == "train"]
    if train:
        worst = max(r["matching_frac"] for r in train)
        out.append({"target": "matching + loss <= 20% of a training step", "value": f"max {100 * worst:.1f}%",
                    "met": worst <= 0.2})
    q = [r for r in rows if r["section"] == "queries" and r["matching_mem_mb"] is not None]
    ours = sorted((r["queries"], r["matching_mem_mb"]) for r in q if r["impl"] == "capslight")
    naive = sorted((r["queries"], r["matching_mem_mb"]) for r in q if r["impl"] == "naive_window")
    if len(ours) >= 2:
        (n0, m0), (n1, m1) = ours[0], ours[-1]
        ratio = (m1 / m0) / (n1 / n0) if m0 > 0 else float("nan")
        out.append({"target": "matching + loss memory linear in the number of queries",
                    "value": f"{m0:.1f} MiB @ {n0} -> {m1:.1f} MiB @ {n1} (growth / query growth = {ratio:.2f})",
                    "met": bool(ratio <= 1.25)})
    if ours and naive:
        n_big, m_big = ours[-1]
        n_small, m_small = naive[0]
        out.append({"target": f"{n_big}-query step fits where a {n_small}-query straightforward step did",
                    "value": f"{m_big:.1f} MiB vs {m_small:.1f} MiB", "met": bool(m_big <= m_small)})
    prec = {(r["precision"], r["channels_last"]): r for r in rows if r["section"] == "precision"}
    if ("bf16", True) in prec:
        r = prec[("bf16", True)]
        out.append({"target": "bf16 + channels_last helps the backbone (about 3x)",
                    "value": f"x{r['speedup_fwd_bwd']:.2f} fwd+bwd, x{r['speedup_fwd']:.2f} fwd vs fp32 NCHW",
                    "met": bool(r["speedup_fwd_bwd"] > 1.0)})
    ex = [r for r in rows if r["section"] == "extract"]
    if ex:
        r = ex[0]
        txt = (f"x{r['describe_over_fwd']:.3f} (1 + describe / forward), x{r['extract_over_fwd']:.3f} (forward + "
               f"describe in one call), x{r['api_over_fwd']:.3f} (CAPS.extract, given keypoints)")
        out.append({"target": "extraction at keypoints <= 1.1x the dense forward", "value": txt,
                    "met": bool(r["describe_over_fwd"] <= 1.1 and r["extract_over_fwd"] <= 1.1)})
    return out


# ----------------------------------------------------------------------------------------------------- output
def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if v is None:
        return "-"
    return str(v)


_COLUMNS = {
    "train": ["backbone", "W", "H", "batch", "queries", "precision", "step_s", "backbone_s", "matching_s",
              "matching_frac", "matching_frac_cpu", "step_mem_mb", "backbone_mem_mb", "matching_mem_mb"],
    "precision": ["backbone", "W", "H", "images", "precision", "channels_last", "backbone_fwd_bwd_s", "dense_fwd_s",
                  "backbone_fwd_bwd_cpu_s", "dense_fwd_cpu_s", "speedup_fwd_bwd", "speedup_fwd"],
    "queries": ["impl", "W", "H", "batch", "queries", "matching_s", "matching_mem_mb"],
    "extract": ["backbone", "W", "H", "keypoints", "precision", "sift_s", "dense_fwd_s", "describe_s",
                "fwd_describe_s", "describe_over_fwd", "extract_over_fwd", "api_given_kp_s", "api_over_fwd",
                "api_sift_s", "images_per_s"],
    "mnn": ["n0", "n1", "dim", "mnn_s"],
    "loader": ["workers", "batch", "W", "H", "queries", "pairs_per_s"],
}


def to_markdown(result: dict[str, Any]) -> str:
    """The benchmark result as markdown: machine, one table per section, targets."""
    m, c = result["machine"], result["config"]
    lines = [f"# capslight benchmark: {m['device']} / {c['preset']}", "",
             f"- machine: {m['device_name']} ({m['cpu_count']} CPUs, {m['torch_threads']} torch threads, "
             f"{m['cpu_capability']}), torch {m['torch']}, python {m['python']}",
             f"- load average at start / end: {m.get('loadavg_start')} / {m.get('loadavg_end')}",
             f"- precision {c['precision']}, channels_last {c['channels_last']}, compile {c['compile']}; "
             f"median of {c['iters']} after {c['warmup']} warm-up; times in seconds, memory in MiB "
             f"({result.get('memory_method')})", ""]
    for sec in SECTIONS:
        rows = [r for r in result["rows"] if r["section"] == sec]
        if not rows:
            continue
        cols = [k for k in _COLUMNS[sec] if any(k in r for r in rows)]
        lines += [f"## {sec}", "", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        lines += ["| " + " | ".join(_fmt(r.get(k)) for k in cols) + " |" for r in rows]
        lines.append("")
    if result.get("targets"):
        lines += ["## targets", "", "| target | measured | met |", "|---|---|---|"]
        lines += [f"| {t['target']} | {t['value']} | {'yes' if t['met'] else 'no'} |" for t in result["targets"]]
        lines.append("")
    if result.get("errors"):
        lines += ["## errors", ""] + [f"- {k}: {v}" for k, v in result["errors"].items()] + [""]
    return "\n".join(lines)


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
        print(_RESULT_TAG + json.dumps(res), flush=True)
        return 0
    if argv[:1] in (["-h"], ["--help"]):
        print(__doc__)
        return 0
    try:
        cfg = resolve_config(argv)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    result = run_bench(cfg)
    return 1 if result["errors"] else 0


if __name__ == "__main__":
    sys.exit(main())
