"""Prediction cache (keypoints, descriptors, scores, matches), reused only while its inputs are unchanged.

One folder per (benchmark, method config) (:meth:`capslight.benchmarks.base.RunContext.cache` names it by a hash
of the method's config, which includes the checkpoint's path, size and mtime, the matcher settings, the data
folder and the code, :func:`code_identity`), and in it one ``.npz`` file per entry (an image's features or a
pair's matches), named by a hash of its key. Each entry records its identity: the cache's fingerprint, its key
and the identity of the files it was computed from (:func:`source_identity`: a content hash of files up to
:data:`HASH_LIMIT` bytes, path + size + mtime of larger ones such as shards). An entry whose identity differs (an
image replaced in place, another config) is recomputed and overwritten.

Why per-entry files rather than one HDF5 file: an entry is written to a temporary file in the same folder and
renamed over its final name (``os.replace``, atomic on POSIX), so a killed run leaves no half entry, and two
evaluations sharing a cache never write into one file: no HDF5 file locks (which fail a second process with
``BlockingIOError`` or, with ``HDF5_USE_FILE_LOCKING=FALSE`` on NFS/Lustre, let two writers corrupt the heap).
Two processes computing the same entry both write complete files; the last rename wins. An entry that still
cannot be read (truncated by a full disk, an array missing) is detected, recomputed and replaced.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import tempfile
import time
import zipfile
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

__all__ = ["PredictionCache", "NullCache", "CacheError", "source_identity", "code_identity", "HASH_LIMIT",
           "CACHE_HINT"]

log = logging.getLogger(__name__)

HASH_LIMIT = 64 << 20  # files up to 64 MiB (images) are identified by content; larger ones (shards) by size + mtime
CACHE_HINT = "set cache.dir=<a writable folder> or cache.enabled=false"
_STALE_TMP_S = 3600.0  # temporary files older than this are left-overs of killed runs

# (path, size, mtime_ns, ctime_ns, inode) -> identity: each image is hashed once per process; ctime changes on any
# write (and cannot be set back like the mtime), so a file rewritten in place is hashed again
_identities: dict[tuple, str] = {}


class CacheError(RuntimeError):
    """The cache folder cannot be used; the message names it and says how to move or disable the cache."""


def _file_identity(path: str | Path) -> str:
    p = Path(path)
    st = p.stat()
    memo = (str(p.resolve()), st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino)
    if memo not in _identities:
        if st.st_size <= HASH_LIMIT:
            h = hashlib.blake2b(digest_size=16)
            with p.open("rb") as f:
                for block in iter(lambda: f.read(1 << 20), b""):
                    h.update(block)
            _identities[memo] = f"blake2b:{h.hexdigest()}"
        else:
            _identities[memo] = f"stat:{memo[0]}:{st.st_size}:{st.st_mtime_ns}"
    return _identities[memo]


def source_identity(sources: str | Path | Iterable[str | Path] | None) -> str:
    """Identity of the files an entry is computed from (``None``: none); ``ValueError`` naming a missing file."""
    if sources is None:
        return ""
    if isinstance(sources, (str, Path)):
        sources = [sources]
    out = []
    for s in sources:
        if s is None:  # an input with no file behind it (arrays given in memory)
            continue
        try:
            out.append(_file_identity(s))
        except FileNotFoundError:
            raise ValueError(f"cache source file not found: {s}") from None
    return ";".join(out)


def code_identity(package_dir: str | Path | None = None) -> str:
    """Identity of the code that computes predictions, for cache keys: a content hash of every ``.py`` file of the
    package (``package_dir``, default the installed ``capslight``) and the versions of the libraries whose output
    enters a prediction (torch, OpenCV, kornia, numpy). An edit anywhere in the package, or another OpenCV (other
    SIFT keypoints), gives another identity, so a cache never serves predictions of code that has changed since.

    Whole package rather than the modules known to matter: a cached prediction depends on the model, the feature,
    keypoint and matching code, the configs' defaults and whatever they import, and a list of those would go stale
    silently; the cost of hashing everything is a recomputation after edits that did not matter.
    """
    import cv2
    import kornia
    import torch

    root = Path(package_dir) if package_dir is not None else Path(__file__).resolve().parents[1]
    files = sorted(root.rglob("*.py"))
    if not files:
        raise ValueError(f"code_identity: no .py files under {root}")
    h = hashlib.blake2b(digest_size=16)
    for f in files:  # the relative path too: a module moved or renamed is other code
        h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    libs = f"torch {torch.__version__}, opencv {cv2.__version__}, kornia {kornia.__version__}, numpy {np.__version__}"
    return f"{h.hexdigest()} ({libs})"


class NullCache:
    """A cache that stores nothing (``cache.enabled=false``)."""

    hits = misses = repaired = 0

    def features(self, key: str, compute: Callable[[], dict[str, np.ndarray]], source=None) -> dict[str, np.ndarray]:
        return compute()

    def matches(self, key: str, compute: Callable[[], np.ndarray], source=None) -> np.ndarray:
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
        path: the cache folder (created with its parents).
        fingerprint: identity of everything that produced the predictions (method config, matcher, data folder);
            an entry stored under another fingerprint is recomputed.
        config: optional JSON-able description written to ``config.json`` for people reading the folder.

    ``features(key, compute, source)`` / ``matches(key, compute, source)``: ``source`` is the file (or files) the
    entry is computed from; a changed file invalidates the entry. ``hits``, ``misses`` and ``repaired`` (entries
    found unreadable and recomputed) count this object's lookups.
    """

    def __init__(self, path: str | Path, fingerprint: str, config: dict | None = None):
        self.path = Path(path)
        self.fingerprint = fingerprint
        self.hits = self.misses = self.repaired = 0
        try:
            for kind in ("features", "matches"):
                (self.path / kind).mkdir(parents=True, exist_ok=True)
            if config is not None and not (self.path / "config.json").is_file():
                self._write_atomic(self.path / "config.json",
                                   lambda f: f.write(json.dumps(config, indent=1, default=str).encode()))
            self._remove_stale_tmp()
        except OSError as e:
            raise CacheError(f"prediction cache {self.path} cannot be used: {e} ({CACHE_HINT})") from e

    # ------------------------------------------------------------------ entries
    def _entry(self, kind: str, key: str) -> Path:
        if not key or key.startswith("/"):
            raise ValueError(f"cache key {key!r} must be a non-empty relative name")
        return self.path / kind / f"{hashlib.sha1(key.encode()).hexdigest()}.npz"

    def _identity(self, key: str, source) -> str:
        return f"{self.fingerprint}|{key}|{source_identity(source)}"

    def _read(self, entry: Path, identity: str) -> dict[str, np.ndarray] | None:
        """The entry's arrays, or ``None`` when absent, stale or unreadable (then counted in ``repaired``)."""
        try:
            with np.load(entry, allow_pickle=False) as z:
                if str(z["__id__"]) != identity:
                    return None  # stale: another input, key or config
                names = [str(n) for n in z["__names__"]]
                return {n: z[n] for n in names}
        except FileNotFoundError:
            return None
        except PermissionError as e:
            raise CacheError(f"prediction cache {self.path}: cannot read {entry}: {e} ({CACHE_HINT})") from e
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
            # a truncated or incomplete entry (a full disk, a copy cut short): recompute it
            log.warning("prediction cache %s: entry %s is unreadable (%s: %s); recomputing it", self.path,
                        entry.name, type(e).__name__, e)
            self.repaired += 1
            return None

    def _write_atomic(self, final: Path, write: Callable) -> None:
        # the temporary file lives in the final folder, so the rename never crosses file systems
        fd, tmp = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                write(f)
            os.replace(tmp, final)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def _store(self, entry: Path, identity: str, arrays: dict[str, np.ndarray]) -> None:
        payload = {n: np.asarray(a) for n, a in arrays.items()}
        if any(n.startswith("__") for n in payload):
            raise ValueError(f"cache entry names must not start with '__': {sorted(payload)}")
        try:
            self._write_atomic(entry, lambda f: np.savez(f, __id__=np.array(identity),
                                                         __names__=np.array(list(payload), dtype=str), **payload))
        except OSError as e:
            raise CacheError(f"prediction cache {self.path}: cannot write {entry}: {e} ({CACHE_HINT})") from e

    def _get(self, kind: str, key: str, source, compute: Callable[[], dict[str, np.ndarray]]) -> dict:
        entry, identity = self._entry(kind, key), self._identity(key, source)
        got = self._read(entry, identity)
        if got is not None:
            self.hits += 1
            return got
        self.misses += 1
        arrays = compute()
        self._store(entry, identity, arrays)
        return arrays

    def features(self, key: str, compute: Callable[[], dict[str, np.ndarray]], source=None) -> dict[str, np.ndarray]:
        return self._get("features", key, source, compute)

    def matches(self, key: str, compute: Callable[[], np.ndarray], source=None) -> np.ndarray:
        return self._get("matches", key, source, lambda: {"matches": np.asarray(compute())})["matches"]

    def _remove_stale_tmp(self) -> None:
        now = time.time()
        for kind in ("features", "matches"):
            for t in (self.path / kind).glob(".*.tmp"):
                try:
                    if now - t.stat().st_mtime > _STALE_TMP_S:
                        t.unlink()
                except FileNotFoundError:  # another process removed it first
                    pass

    def close(self) -> None:
        pass  # nothing is held open between lookups

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
