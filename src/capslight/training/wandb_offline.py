"""Read an offline W&B run (``wandb/offline-run-*/run-*.wandb``) without syncing it.

The file is W&B's record log: a 7-byte file header, then LevelDB-log-style chunks (4-byte CRC, 2-byte length,
1-byte type) in 32 KiB blocks, each record a ``wandb_internal_pb2.Record`` protobuf. Used by the tests to check what
a run logged, and handy to inspect a cluster run before ``wandb sync``.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

_BLOCK = 32 * 1024
_HEADER = 7
_FULL, _FIRST, _MIDDLE, _LAST = 1, 2, 3, 4


def _records(path: Path):
    data = Path(path).read_bytes()
    if len(data) < _HEADER or data[:4] != b":W&B":
        raise ValueError(f"{path}: not a W&B run file (bad header)")
    pos, buf = _HEADER, b""
    while pos + _HEADER <= len(data):
        left_in_block = _BLOCK - (pos % _BLOCK)
        if left_in_block < _HEADER:  # block trailer padding
            pos += left_in_block
            continue
        _crc, length, kind = struct.unpack("<IHB", data[pos : pos + _HEADER])
        chunk = data[pos + _HEADER : pos + _HEADER + length]
        pos += _HEADER + length
        if kind == _FULL:
            yield chunk
        elif kind == _FIRST:
            buf = chunk
        elif kind == _MIDDLE:
            buf += chunk
        elif kind == _LAST:
            yield buf + chunk
            buf = b""
        elif kind == 0 and length == 0:
            # zero padding at the end of a block
            pos += (_BLOCK - pos % _BLOCK) % _BLOCK
        else:
            raise ValueError(f"{path}: corrupt record at byte {pos}")


def read_offline_run(run_dir: str | Path, wait_s: float = 0.0) -> dict[str, Any]:
    """``{"history": [ {key: value} ... ], "config": {...}, "summary": {...}, "finished": bool}`` of an offline run.

    ``wandb.finish()`` can return before W&B's writer process has flushed the file; ``wait_s`` re-reads it until
    the run's exit record is there (or the time is up).
    """
    import time

    deadline = time.monotonic() + wait_s
    while True:
        run = _read_once(Path(run_dir))
        if run["finished"] or time.monotonic() >= deadline:
            return run
        time.sleep(0.5)


def _read_once(run_dir: Path) -> dict[str, Any]:
    from wandb.proto import wandb_internal_pb2 as pb

    files = sorted(run_dir.glob("run-*.wandb"))
    if not files:
        raise FileNotFoundError(f"no run-*.wandb in {run_dir}")
    finished = False
    history: list[dict[str, Any]] = []
    config: dict[str, Any] = {}
    summary: dict[str, Any] = {}

    def val(item) -> Any:
        try:
            return json.loads(item.value_json)
        except ValueError:
            return item.value_json

    def key(item) -> str:
        return item.key or "/".join(item.nested_key)

    for raw in _records(files[0]):
        rec = pb.Record()
        rec.ParseFromString(raw)
        kind = rec.WhichOneof("record_type")
        if kind == "history":
            history.append({key(i): val(i) for i in rec.history.item})
        elif kind == "config":
            config.update({key(i): val(i) for i in rec.config.update})
        elif kind == "summary":
            summary.update({key(i): val(i) for i in rec.summary.update})
        elif kind == "exit":
            finished = True
    return {"history": history, "config": config, "summary": summary, "finished": finished}


def logged_keys(run_dir: str | Path) -> set[str]:
    return {k for row in read_offline_run(run_dir)["history"] for k in row}
