"""The ``loader`` rows: the training data loader's pairs/s (decode, resize, queries, depth ground truth, jitter,
collate) with 0 and 2 workers, on ``data_root``'s shards or a small synthetic set rendered to a temporary folder."""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from capslight.perf.config import BenchConfig

__all__ = ["loader_throughput", "section_loader"]


def loader_throughput(
    shards: str | Path | Sequence[str | Path],
    workers: int = 0,
    n_batches: int = 20,
    batch_size: int = 4,
    image_size: tuple[int, int] = (240, 320),
    num_queries: int = 500,
    augment: bool = True,
    warmup: int = 2,
) -> float:
    """Training-style pairs per second of ``PosePairDataset`` over ``shards`` (after ``warmup`` batches).

    Includes decoding, resizing, query sampling, ground truth from depth, colour jitter and collation.
    """
    from torch.utils.data import DataLoader

    from capslight.data.datamodule import worker_init
    from capslight.data.dataset import PosePairDataset

    ds = PosePairDataset(shards, image_size=image_size, num_queries=num_queries, augment=augment)
    keys = [k % len(ds) for k in range((n_batches + warmup) * batch_size)]
    dl = DataLoader(ds, batch_size=batch_size, sampler=keys, num_workers=workers,
                    worker_init_fn=worker_init if workers > 0 else None)
    it = iter(dl)
    for _ in range(warmup):  # worker start-up and first file opens are not throughput
        next(it)
    t0 = time.perf_counter()
    n = 0
    for b in it:
        n += len(b["pair_id"])
    return n / (time.perf_counter() - t0)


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
    """:func:`loader_throughput` with each of ``loader_workers``."""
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
