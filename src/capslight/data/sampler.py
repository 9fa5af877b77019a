"""A train loader whose position can be checkpointed, so a resumed run sees exactly the batches it would have seen.

Lightning saves the ``state_dict`` of a train ``DataLoader`` that has one (``_Stateful``) and restores it when it
resumes mid-epoch; a plain ``DataLoader`` would restart the epoch from its first batch and the resumed run would
train on different data. The order is a function of ``(seed, epoch)`` only, and each index carries its epoch
(``k = epoch * n + i``) so that per-sample randomness (jitter, query sampling) can be derived from ``(seed, k)``
inside any worker — the same batches with 0 or N workers.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import torch
from torch.utils.data import DataLoader, Sampler


def _dist_rank_world() -> tuple[int, int]:
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        return torch.distributed.get_rank(), torch.distributed.get_world_size()
    return 0, 1


class EpochSeededSampler(Sampler[int]):
    """Shuffled indices from ``(seed, epoch)``, sharded across DDP ranks, able to start mid-epoch.

    Yields ``epoch * n + i`` (decode with :func:`decode_index`), or ``(epoch, i, H, W)`` while :attr:`image_size`
    is set. Each rank gets every ``world``-th element of the
    permutation (padded by wrapping so all ranks have the same length, as DDP requires).
    """

    def __init__(self, n: int, seed: int, shuffle: bool = True):
        if n <= 0:
            raise ValueError(f"EpochSeededSampler: n={n} must be > 0 (an empty dataset?)")
        self.n, self.seed, self.shuffle = n, seed, shuffle
        self.epoch = 0
        self.start = 0  # samples of this rank already consumed in the current epoch (set on resume)
        # (H, W) to load the next samples at (progressive resizing, curriculum.image_size_start), or None: the
        # dataset's own image_size. With it, the keys are (epoch, i, H, W) instead of epoch * n + i.
        self.image_size: tuple[int, int] | None = None

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def _indices(self) -> list[int]:
        if self.shuffle:
            g = torch.Generator().manual_seed(self.seed * 1_000_003 + self.epoch)
            perm = torch.randperm(self.n, generator=g).tolist()
        else:
            perm = list(range(self.n))
        rank, world = _dist_rank_world()
        per_rank = -(-self.n // world)
        perm = (perm * (1 + per_rank * world // self.n))[: per_rank * world]
        return perm[rank::world]

    def __len__(self) -> int:
        _, world = _dist_rank_world()
        return -(-self.n // world)

    def __iter__(self) -> Iterator[int | tuple[int, int, int, int]]:
        idx = self._indices()[self.start :]
        self.start = 0
        return self._keys(self.epoch, idx)

    def _keys(self, epoch: int, idx: list[int]) -> Iterator[int | tuple[int, int, int, int]]:
        # read per sample, not per pass: a progressive-resizing switch takes effect within the pass, and the keys
        # reach the workers from this process, so it holds with any number of them (a worker's dataset copy
        # could not see a size changed in the trainer's process)
        base = epoch * self.n
        for i in idx:
            size = self.image_size
            yield base + i if size is None else (epoch, i, *size)


def decode_index(k: int, n: int) -> tuple[int, int]:
    """``k = epoch * n + i`` -> ``(epoch, i)``."""
    return k // n, k % n


class ResumableDataLoader(DataLoader):
    """A ``DataLoader`` that serves one continuous stream of batches, pass after pass, and checkpoints its position.

    The position is the number of batches trained on so far (over all passes): pass ``p = pos // len`` in the
    order of ``(seed, p)``, from batch ``pos % len`` on. Lightning's own epoch counter is not used for the order:
    a run stopped by ``max_steps`` or a signal mid-pass is counted by Lightning as a finished epoch, and resuming
    from Lightning's count would skip the rest of the pass.
    """

    def __init__(self, dataset, *, sampler: EpochSeededSampler, batch_size: int, **kwargs: Any):
        super().__init__(dataset, sampler=sampler, batch_size=batch_size, drop_last=True, **kwargs)
        self._pos = 0  # batches handed out over all passes
        # Lightning's fetcher pre-fetches a batch, so "batches handed out" runs ahead of "batches trained on". The
        # LightningModule sets this to report the trainer's own count of processed batches at save time.
        self.progress_fn = None

    def __iter__(self):
        sampler: EpochSeededSampler = self.sampler  # type: ignore[assignment]
        n = len(self)
        if n == 0:
            return
        epoch, b = divmod(self._pos, n)
        sampler.set_epoch(epoch)
        sampler.start = b * self.batch_size
        for batch in super().__iter__():
            self._pos += 1
            yield batch

    def __len__(self) -> int:
        return len(self.sampler) // self.batch_size  # type: ignore[arg-type]

    def state_dict(self) -> dict[str, int]:
        pos = int(self.progress_fn()) if self.progress_fn is not None else self._pos
        return {"batches": pos}

    def load_state_dict(self, state: dict[str, int]) -> None:
        self._pos = int(state["batches"])
