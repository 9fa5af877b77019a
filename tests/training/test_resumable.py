"""The resumable train loader: order from (seed, epoch), mid-epoch restart, checkpointable position."""

from __future__ import annotations

import torch
from torch.utils.data import Dataset

from capslight.data.sampler import EpochSeededSampler, ResumableDataLoader, decode_index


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


def test_resume_mid_pass_continues_with_the_same_batches():
    ds = _Echo(12)
    full = ResumableDataLoader(ds, sampler=EpochSeededSampler(12, seed=5), batch_size=3)
    ref = _batches(full) + _batches(full)  # two passes, the second in pass 1's order
    assert ref[:4] != ref[4:] and all(decode_index(k, 12)[0] == 1 for b in ref[4:] for k in b)
    part = ResumableDataLoader(ds, sampler=EpochSeededSampler(12, seed=5), batch_size=3)
    it = iter(part)
    first = [next(it).tolist() for _ in range(3)]
    state = part.state_dict()
    assert state == {"batches": 3}
    resumed = ResumableDataLoader(ds, sampler=EpochSeededSampler(12, seed=5), batch_size=3)
    resumed.load_state_dict(state)
    # Whatever epoch number Lightning passes, the stream continues where it stopped.
    resumed.sampler.set_epoch(7)
    assert first + _batches(resumed) + _batches(resumed) == ref


def test_progress_fn_overrides_prefetch_position():
    dl = ResumableDataLoader(_Echo(8), sampler=EpochSeededSampler(8, seed=0), batch_size=2)
    it = iter(dl)
    next(it), next(it), next(it)  # a pre-fetching consumer ran one batch ahead
    dl.progress_fn = lambda: 2
    assert dl.state_dict() == {"batches": 2}


class _Sized(_Echo):
    """A sample that says the key it was given and the size it was loaded at (PosePairDataset's key forms)."""

    def __getitem__(self, key):
        if isinstance(key, int):
            epoch, i, size = *divmod(key, self.n), (0, 0)
        else:
            epoch, i, size = key[0], key[1], tuple(key[2:])
        return torch.tensor([epoch * self.n + i, *size])


def test_a_size_set_mid_pass_reaches_the_next_samples_with_and_without_workers():
    """Progressive resizing: the sampler's image_size is read per sample, in the loader's own process, so a change
    mid-pass reaches the workers too; the order of the samples is the one without sizes."""
    ref = [b.tolist() for b in ResumableDataLoader(_Echo(12), sampler=EpochSeededSampler(12, seed=2), batch_size=3)]
    for workers in (0, 2):
        sampler = EpochSeededSampler(12, seed=2)
        sampler.image_size = (64, 96)
        dl = ResumableDataLoader(_Sized(12), sampler=sampler, batch_size=3, num_workers=workers, prefetch_factor=1
                                 if workers else None)
        seen = []
        for k, b in enumerate(dl):
            seen.append(b)
            if k == 0:
                sampler.image_size = None  # the size of data.image_size from now on
        assert [b[:, 0].tolist() for b in seen] == ref, workers
        sizes = [tuple(b[0, 1:].tolist()) for b in seen]
        lag = 1 + workers  # the batches already handed to the workers keep their size
        assert sizes[0] == (64, 96) and sizes[-1] == (0, 0), (workers, sizes)
        assert sizes == [(64, 96)] * sizes.count((64, 96)) + [(0, 0)] * sizes.count((0, 0))
        assert 1 <= sizes.count((64, 96)) <= 1 + lag, (workers, sizes)
