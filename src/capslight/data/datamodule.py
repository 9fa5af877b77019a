"""``PosePairDataModule``: train/val/test ``PosePairDataset``s over shard globs, built from ``DataConfig``."""

from __future__ import annotations

import logging
from typing import Any

import lightning as L
import torch
from torch.utils.data import DataLoader

from capslight.config import cfg_get
from capslight.data.dataset import PosePairDataset
from capslight.data.sampler import EpochSeededSampler, ResumableDataLoader

__all__ = ["PosePairDataModule", "worker_init"]

log = logging.getLogger(__name__)


def worker_init(_worker_id: int) -> None:
    """One intra-op thread per worker: the workers already use the cores (and no RNG is seeded here on purpose:
    all per-sample randomness comes from ``(seed, epoch, index)``)."""
    torch.set_num_threads(1)


class PosePairDataModule(L.LightningDataModule):
    """Shards -> fixed-size batches of the contract in ``docs/contracts.md``.

    ``PosePairDataModule(cfg.data, seed=cfg.seed)``. The shard globs are ``cfg.train_shards`` etc. (interpolated
    from ``cfg.root``; the training set also pools ``cfg.extra_train_shards``); HDF5 files are opened lazily in
    each worker. ``bad_samples`` / ``bad_shards`` count the samples that were replaced because their data were bad
    (summed over the splits that were set up).
    """

    def __init__(self, cfg: Any, seed: int = 0):
        super().__init__()
        self.cfg = cfg
        self.seed = int(seed)
        self.train_set: PosePairDataset | None = None
        self.val_set: PosePairDataset | None = None
        self.test_set: PosePairDataset | None = None
        self._train_sampler: EpochSeededSampler | None = None

    def _dataset(self, split: str) -> PosePairDataset:
        c = self.cfg
        train = split == "train"
        shards = cfg_get(c, f"{split}_shards")
        if shards is None:
            raise ValueError(f"data.{split}_shards is not set")
        shards = [shards] if isinstance(shards, str) else list(shards)
        if train:
            shards += list(cfg_get(c, "extra_train_shards", None) or [])
        return PosePairDataset(
            shards[0] if len(shards) == 1 else shards,
            image_size=list(cfg_get(c, "image_size", (240, 320))),
            num_queries=int(cfg_get(c, "num_queries", 500)),
            sift_fraction=float(cfg_get(c, "sift_fraction", 0.9)),
            augment=train and bool(cfg_get(c, "augment", True)),
            jitter=cfg_get(c, "color_jitter"),
            seed=self.seed + {"train": 0, "val": 1, "test": 2}[split],
            max_rotation_deg=cfg_get(c, "max_rotation_deg"),
            max_pairs=None if train else cfg_get(c, "max_val_pairs"),
            depth_rel_tol=float(cfg_get(c, "depth_rel_tol", 0.05)),
            query_pruning=str(cfg_get(c, "query_pruning", "exact")),
            max_bad_fraction=float(cfg_get(c, "max_bad_fraction", 0.01)),
        )

    def setup(self, stage: str | None = None) -> None:
        for split, stages in (("train", (None, "fit")), ("val", (None, "fit", "validate")), ("test", (None, "test"))):
            if stage in stages and getattr(self, f"{split}_set") is None:
                ds = self._dataset(split)
                setattr(self, f"{split}_set", ds)
                log.info("data %s: %d pairs from %d shard(s) under %s", split, len(ds), len(ds.shard_paths),
                         sorted({str(p.parent) for p in ds.shard_paths}))

    def summary(self) -> dict[str, dict[str, Any]]:
        """``{split: {"pairs": n, "shards": [path, ...]}}`` for the splits set up (a run's ``results.json``)."""
        return {split: {"pairs": len(ds), "shards": [str(p) for p in ds.shard_paths]}
                for split, ds in (("train", self.train_set), ("val", self.val_set), ("test", self.test_set))
                if ds is not None}

    def fingerprints(self) -> dict[str, str]:
        """``{split: PosePairDataset.fingerprint()}`` for the splits set up: the content a run trained (and chose its
        best checkpoint) on, recorded in its checkpoints and ``results.json`` and checked on a resume."""
        return {split: ds.fingerprint() for split, ds in (("train", self.train_set), ("val", self.val_set),
                                                           ("test", self.test_set)) if ds is not None}

    def _loader(self, ds: PosePairDataset, train: bool) -> DataLoader:
        workers = int(cfg_get(self.cfg, "num_workers", 0))
        bs = int(cfg_get(self.cfg, "batch_size", 4))
        kw = dict(num_workers=workers, worker_init_fn=worker_init if workers > 0 else None,
                  persistent_workers=False, pin_memory=False)
        if train:
            if len(ds) < bs:
                raise ValueError(f"data.batch_size={bs} is larger than the {len(ds)} training pairs")
            # Shuffled from (seed, epoch), sharded across DDP ranks, resumable mid-epoch; indices carry the
            # epoch, so the dataset derives per-sample randomness from (seed, epoch, index). Full batches only.
            self._train_sampler = EpochSeededSampler(len(ds), seed=self.seed, shuffle=True)
            return ResumableDataLoader(ds, sampler=self._train_sampler, batch_size=bs, **kw)
        return DataLoader(ds, batch_size=bs, shuffle=False, drop_last=False, **kw)

    def train_dataloader(self) -> DataLoader:
        if self.train_set is None:
            self.setup("fit")
        return self._loader(self.train_set, train=True)

    def val_dataloader(self) -> DataLoader:
        if self.val_set is None:
            self.setup("validate")
        return self._loader(self.val_set, train=False)

    def test_dataloader(self) -> DataLoader:
        if self.test_set is None:
            self.setup("test")
        return self._loader(self.test_set, train=False)

    def set_train_image_size(self, size: tuple[int, int] | None) -> None:
        """Load the training samples that the loader asks for from now on at ``size`` ``(H, W)``; None:
        ``data.image_size`` (progressive resizing, ``curriculum.image_size_start``). The batches that the loader has
        already fetched keep their size: one batch in the training process, up to ``prefetch_factor`` per worker."""
        if self._train_sampler is None:
            raise RuntimeError("set_train_image_size: the training loader does not exist yet (train_dataloader())")
        self._train_sampler.image_size = None if size is None else (int(size[0]), int(size[1]))

    def set_epoch(self, epoch: int) -> None:
        """Reshuffle the training order (Lightning also calls the sampler's ``set_epoch`` itself)."""
        if self._train_sampler is not None:
            self._train_sampler.set_epoch(epoch)

    # -- bad-sample counters -----------------------------------------------------------------------------------
    def _sets(self) -> list[PosePairDataset]:
        return [d for d in (self.train_set, self.val_set, self.test_set) if d is not None]

    @property
    def bad_samples(self) -> int:
        return sum(d.bad_samples for d in self._sets())

    @property
    def bad_shards(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for d in self._sets():
            for k, v in d.bad_shards.items():
                out[k] = out.get(k, 0) + v
        return out
