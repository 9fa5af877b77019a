"""Options of ``python -m capslight.perf``: :class:`BenchConfig`, its presets and their parsing."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from capslight.cli_args import option, parse_args

__all__ = ["BenchConfig", "PRESETS", "SECTIONS", "auto_precision", "resolve_config"]

SECTIONS = ("train", "precision", "queries", "extract", "mnn", "loader")


@dataclass
class BenchConfig:
    """Speed and memory benchmarks of capslight (make bench): writes <out>/<device>-<preset>.json and .md.
    A null key takes the preset's value (quick on a CPU, full on CUDA; minimal is the smoke test)."""

    preset: str = option("auto", help="auto (quick on CPU, full on CUDA) | quick | full | minimal")
    device: str = option("auto", help="auto | cpu | cuda")
    precision: str = option("auto", help="train/extract rows: auto (bf16 where native: "
                                         "capslight.training.precision) | bf16 | fp32")
    train_precisions: list[str] | None = option(None, help="precisions of the train rows, measured side by side "
                                                           "(null: [fp32,bf16]); the extract rows use precision")
    channels_last: bool = option(True, help="memory format of the backbone in the train/extract rows")
    # 8 is `make train`'s recipe (experiment=cpu_default), 16 the paper's and the schema default's
    coarse_stride: int = option(8, help="the coarse map's stride in every network row (8: make train's recipe)")
    # 1 is `make train`'s recipe (model.backbone.layer3_blocks), null the paper's whole layer3
    layer3_blocks: int | None = option(1, help="layer3 blocks of every network row (1: make train's recipe; "
                                                "null: all, the paper's)")
    compile: bool = option(False, help="torch.compile the backbone (CUDA; very slow to compile on a CPU)")
    backbones: list[str] | None = option(None, help="backbones, e.g. [resnet18,resnet50]")
    sizes: list[list[int]] | None = option(None, help="image sizes [[H,W],...]")
    batches: list[int] | None = option(None, help="batch sizes")
    num_queries: int | None = option(None, help="queries per image pair")
    query_scaling: list[int] | None = option(None, help="query counts of the queries section")
    iters: int | None = option(None, help="timed iterations (the median is reported)")
    warmup: int | None = option(None, help="untimed iterations first")
    extract_size: list[int] | None = option(None, help="image size [H,W] of the extract section")
    num_keypoints: int | None = option(None, help="SIFT keypoints of the extract section")
    mnn_size: int | None = option(None, help="descriptors per side of the mnn section")
    loader_pairs: int | None = option(None, help="pairs read per loader measurement")
    loader_workers: list[int] | None = option(None, help="loader worker counts")
    loader_batch: int | None = option(None, help="loader batch size")
    data_root: str | None = option(None, help="shards for the loader (null: data/synth, or a tiny one rendered to "
                                              "a temp dir)")
    sections: list[str] = option(help=f"sections to run, of [{','.join(SECTIONS)}]", factory=lambda: list(SECTIONS))
    out: str = option("experiments/bench", help="folder of the JSON and markdown")
    isolate: bool = option(True, help="CPU: one fresh subprocess per memory row (false: in-process, memory not "
                                      "measured)")
    # On a machine whose cores are busy with other processes, OpenMP barriers wait for descheduled threads and 2
    # threads can be ~10x slower than 1.
    threads: int | None = option(None, help="torch intra-op threads (null: torch's default, one per core)")
    seed: int = option(0, help="random seed")


PRESETS: dict[str, dict[str, Any]] = {
    # make train's two training sizes: data.image_size and progressive resizing's first phase (experiment=cpu_default)
    "quick": dict(backbones=["resnet18"], sizes=[[192, 256], [144, 192]], batches=[2], num_queries=500,
                  query_scaling=[500, 1000, 2000], iters=5, warmup=1, extract_size=[480, 640], num_keypoints=2000,
                  mnn_size=4000, loader_pairs=24, loader_workers=[0, 2], loader_batch=2),
    "full": dict(backbones=["resnet18", "resnet50"], sizes=[[240, 320], [480, 640]], batches=[2, 6],
                 num_queries=500, query_scaling=[500, 1000, 2000], iters=10, warmup=2, extract_size=[480, 640],
                 num_keypoints=2000, mnn_size=4000, loader_pairs=96, loader_workers=[0, 2], loader_batch=6),
    "minimal": dict(backbones=["resnet18"], sizes=[[64, 96]], batches=[1], num_queries=16, query_scaling=[16, 32],
                    iters=1, warmup=0, extract_size=[64, 96], num_keypoints=64, mnn_size=256, loader_pairs=2,
                    loader_workers=[0, 2], loader_batch=1),
}


def auto_precision(device: str) -> str:
    """``precision=auto`` of the bench: ``bf16`` on CUDA and on a CPU with native bf16, else ``fp32`` (the CPU rule
    of ``trainer.precision=auto``, :func:`capslight.training.precision.cpu_has_fast_bf16`)."""
    from capslight.training.precision import cpu_has_fast_bf16

    return "bf16" if device == "cuda" or cpu_has_fast_bf16() else "fp32"


def resolve_config(argv: list[str]) -> BenchConfig:
    """Parse ``key=value`` overrides (:mod:`capslight.cli_args`) into a :class:`BenchConfig` with presets filled.

    Raises:
        ValueError: an unknown key, a value of the wrong type (:class:`capslight.cli_args.UsageError`), an unknown
            preset/section/precision.
    """
    c = parse_args(BenchConfig, argv)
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
        c.precision = auto_precision(c.device)
    if c.precision not in ("bf16", "fp32"):
        raise ValueError(f"precision={c.precision!r} is not auto|bf16|fp32")
    if c.train_precisions is None:
        c.train_precisions = ["fp32", "bf16"]  # both, so that a regression in either shows on any machine
    bad = [p for p in c.train_precisions if p not in ("bf16", "fp32")]
    if bad or not c.train_precisions:
        raise ValueError(f"train_precisions={c.train_precisions} must be a non-empty list of fp32|bf16")
    # the network's own checks (imported here: it loads torch)
    from capslight.config import BACKBONES
    from capslight.models.backbone import COARSE_STRIDES, layer3_blocks_error

    if c.coarse_stride not in COARSE_STRIDES:
        raise ValueError(f"coarse_stride={c.coarse_stride} is not one of {COARSE_STRIDES} (model.coarse_stride)")
    for bb in c.backbones:
        if bb not in BACKBONES:
            raise ValueError(f"backbones: unknown {bb!r} (known: {BACKBONES})")
        err = layer3_blocks_error(bb, c.layer3_blocks, key="layer3_blocks")
        if err:
            raise ValueError(err)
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
