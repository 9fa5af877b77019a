"""The resumable train loader: order from (seed, epoch), mid-epoch restart, checkpointable position."""

from __future__ import annotations

import torch
from torch.utils.data import Dataset

from capslight.training.resumable import EpochSeededSampler, ResumableDataLoader, decode_index


class _Echo(Dataset):
    def __init__(self, n):
        self.n = n

    def __len__(self):
        return self.n

    def __getitem__(self, k):
        return torch.tensor(k)


def _batches(dl):
    return [b.tolist() for b in dl]


def test_order_depends_on_seed_and_epoch_only():
    a, b, c = EpochSeededSampler(10, seed=3), EpochSeededSampler(10, seed=3), EpochSeededSampler(10, seed=4)
    assert list(a) == list(b) != list(c)
    a.set_epoch(1)
    e1 = list(a)
    assert e1 != list(b)
    # Every index carries its epoch, and each epoch is a permutation.
    assert sorted(decode_index(k, 10)[1] for k in e1) == list(range(10))
    assert {decode_index(k, 10)[0] for k in e1} == {1}


def test_same_batches_with_and_without_workers():
    ds = _Echo(12)
    d0 = ResumableDataLoader(ds, sampler=EpochSeededSampler(12, seed=1), batch_size=3, num_workers=0)
    d2 = ResumableDataLoader(ds, sampler=EpochSeededSampler(12, seed=1), batch_size=3, num_workers=2)
    assert _batches(d0) == _batches(d2)


def test_resume_mid_epoch_continues_with_the_same_batches():
    ds = _Echo(12)
    full = ResumableDataLoader(ds, sampler=EpochSeededSampler(12, seed=5), batch_size=3)
    ref = _batches(full)
    part = ResumableDataLoader(ds, sampler=EpochSeededSampler(12, seed=5), batch_size=3)
    it = iter(part)
    first = [next(it).tolist(), next(it).tolist()]
    state = part.state_dict()
    assert state == {"epoch": 0, "batches": 2}
    resumed = ResumableDataLoader(ds, sampler=EpochSeededSampler(12, seed=5), batch_size=3)
    resumed.load_state_dict(state)
    assert first + _batches(resumed) == ref
    # After a finished epoch the next starts at its beginning, in the next epoch's order.
    s = resumed.sampler
    s.set_epoch(1)
    nxt = _batches(resumed)
    assert len(nxt) == 4 and all(decode_index(k, 12)[0] == 1 for b in nxt for k in b)


def test_progress_fn_overrides_prefetch_position():
    dl = ResumableDataLoader(_Echo(8), sampler=EpochSeededSampler(8, seed=0), batch_size=2)
    it = iter(dl)
    next(it), next(it), next(it)  # a pre-fetching consumer ran one batch ahead
    dl.progress_fn = lambda: (0, 2)
    assert dl.state_dict() == {"epoch": 0, "batches": 2}
