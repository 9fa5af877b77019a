"""The lock a writer of shards holds while it writes them: ``fcntl.flock`` on a lock file (the synth build's
``out/.lock``; a converter's in the temp folder, :func:`capslight.data.shard_build.shard_lock_path`).

Two writers of the same shards would write, skip and remove each other's files, and the last manifest written need
not match the shards left (HDF5's own file locking, which may be off, does not cover that). ``flock`` is released by
the kernel when the holder exits, however it ends (SIGKILL included), so a killed writer leaves no stale lock; the
lock file itself stays (removing it would let a third writer lock a new file while a second holds the old). The file
holds the holder's pid, host and start time, which a refused writer names.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["exclusive_lock"]


@contextmanager
def exclusive_lock(path: Path, busy: str) -> Iterator[None]:
    """Hold ``path`` (created if absent) exclusively for the ``with`` block.

    Raises:
        ValueError: another process holds it: ``"<busy> (<holder>; lock <path>)..."``, naming the holder.
    """
    import fcntl

    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        holder = os.read(fd, 512).decode(errors="replace").strip() or "a process that has not yet said who it is"
        os.close(fd)
        raise ValueError(f"{busy} ({holder}; lock {path}); wait for it to finish or write into another folder") \
            from None
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()}, since {time.strftime('%Y-%m-%d %H:%M:%S')}"
                      .encode(), 0)
        yield
    finally:
        os.close(fd)
