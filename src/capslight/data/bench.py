"""Loader throughput (used by ``make bench``)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

from torch.utils.data import DataLoader

from capslight.data.datamodule import worker_init
from capslight.data.dataset import PosePairDataset

__all__ = ["loader_throughput"]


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
