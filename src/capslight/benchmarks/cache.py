"""HDF5 cache of predictions (keypoints, descriptors, scores, matches), reused unless their config changed.

One file per (benchmark, method): the file's ``fingerprint`` attribute is a hash of the method's config (which
includes the checkpoint's path, size and mtime) plus the matcher settings; a different fingerprint empties the
file. Keys are image names / pair names; ``/`` in them becomes a nested group, as in hloc's files.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np

__all__ = ["PredictionCache", "NullCache"]


class NullCache:
    """A cache that stores nothing (``cache.enabled=false``)."""

    def features(self, key: str, compute: Callable[[], dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
        return compute()

    def matches(self, key: str, compute: Callable[[], np.ndarray]) -> np.ndarray:
        return compute()

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class PredictionCache:
    """Get-or-compute store for per-image features and per-pair match indices.

    Args:
        path: the HDF5 file (created with its parents).
        fingerprint: identity of everything that produced the predictions; a stored file with another
            fingerprint is discarded.
    """

    def __init__(self, path: str | Path, fingerprint: str):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fingerprint = fingerprint
        self.hits = 0
        self.misses = 0
        self._h5 = h5py.File(self.path, "a")
        if self._h5.attrs.get("fingerprint") != fingerprint:
            self._h5.close()
            self._h5 = h5py.File(self.path, "w")
            self._h5.attrs["fingerprint"] = fingerprint

    @staticmethod
    def _key(kind: str, key: str) -> str:
        if not key or key.startswith("/"):
            raise ValueError(f"cache key {key!r} must be a non-empty relative name")
        return f"{kind}/{key}"

    def features(self, key: str, compute: Callable[[], dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
        k = self._key("features", key)
        if k in self._h5:
            self.hits += 1
            g = self._h5[k]
            return {name: g[name][()] for name in g}
        self.misses += 1
        feats = compute()
        g = self._h5.create_group(k)
        for name, arr in feats.items():
            g.create_dataset(name, data=np.asarray(arr))
        self._h5.flush()
        return feats

    def matches(self, key: str, compute: Callable[[], np.ndarray]) -> np.ndarray:
        k = self._key("matches", key)
        if k in self._h5:
            self.hits += 1
            return self._h5[k][()]
        self.misses += 1
        m = np.asarray(compute())
        self._h5.create_dataset(k, data=m)
        self._h5.flush()
        return m

    def close(self) -> None:
        if self._h5.id.valid:
            self._h5.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
