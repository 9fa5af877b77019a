"""Read an offline W&B run (``wandb/offline-run-*/run-*.wandb``) without syncing it.

The file is W&B's record log: a 7-byte file header, then LevelDB-log-style chunks (4-byte CRC, 2-byte length,
1-byte type) in 32 KiB blocks, each record a ``wandb_internal_pb2.Record`` protobuf. Used by the tests to check what
a run logged (test-only: not part of the package).
"""

from __future__ import annotations

import json
import struct
import time
import zlib
from pathlib import Path
from typing import Any

_BLOCK = 32 * 1024
_HEADER = 7
_FULL, _FIRST, _MIDDLE, _LAST = 1, 2, 3, 4


class _Tail(Exception):
    """The file ends inside a record: W&B's writer is still writing it (or died while writing it)."""


def _chunks(path: Path, data: bytes):
    """Yield ``(offset, kind, payload)`` for every chunk whose CRC checks; raise :class:`_Tail` at a partial end.

    The CRC is zlib's CRC-32 over the type byte and the payload (W&B's writer uses the IEEE polynomial, not
    LevelDB's masked CRC-32C). A bad CRC in the last chunk of the file is a write in progress; anywhere else it is
    corruption and names the byte offset.
    """
    pos = _HEADER
    while pos < len(data):
        left_in_block = _BLOCK - (pos % _BLOCK)
        if left_in_block < _HEADER:  # block trailer: too short for a chunk header, zero-filled
            pos += left_in_block
            continue
        if pos + _HEADER > len(data):
            raise _Tail
        crc, length, kind = struct.unpack("<IHB", data[pos : pos + _HEADER])
        if kind == 0 and length == 0 and crc == 0:  # zero padding up to the end of the block
            pos += left_in_block
            continue
        end = pos + _HEADER + length
        if end > len(data):
            raise _Tail
        payload = data[pos + _HEADER : end]
        if zlib.crc32(bytes([kind]) + payload) & 0xFFFFFFFF != crc:
            if data[end:].strip(b"\0") == b"":
                raise _Tail
            raise ValueError(f"{path}: corrupt W&B record at byte {pos} (checksum mismatch)")
        yield pos, kind, payload
        pos = end


def _records(path: Path):
    """Yield ``(offset, record bytes)``, joining FIRST/MIDDLE/LAST chunks. Raises :class:`_Tail` at a partial end."""
    data = Path(path).read_bytes()
    if len(data) < _HEADER or data[:4] != b":W&B":
        raise ValueError(f"{path}: not a W&B run file (bad header)")
    buf, start = None, 0
    for pos, kind, payload in _chunks(path, data):
        if kind == _FULL and buf is None:
            yield pos, payload
        elif kind == _FIRST and buf is None:
            buf, start = payload, pos
        elif kind == _MIDDLE and buf is not None:
            buf += payload
        elif kind == _LAST and buf is not None:
            yield start, buf + payload
            buf = None
        else:
            raise ValueError(f"{path}: corrupt W&B record at byte {pos} (chunk type {kind} out of order)")
    if buf is not None:
        raise _Tail


def read_offline_run(run_dir: str | Path, wait_s: float = 0.0) -> dict[str, Any]:
    """``{"history": [ {key: value} ... ], "config": {...}, "summary": {...}, "finished": bool}`` of an offline run.

    Safe to call while the run is still being written: a record cut off at the end of the file is left out (and
    ``finished`` is False) rather than misparsed. ``wandb.finish()`` can return before W&B's writer process has
    flushed the file; ``wait_s`` re-reads it until the run's exit record is there (or the time is up).
    """
    deadline = time.monotonic() + wait_s
    while True:
        run = _read_once(Path(run_dir))
        if run["finished"] or time.monotonic() >= deadline:
            return run
        time.sleep(0.5)


def _read_once(run_dir: Path) -> dict[str, Any]:
    from google.protobuf.message import DecodeError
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

    complete = True
    try:
        for pos, raw in _records(files[0]):
            rec = pb.Record()
            try:
                rec.ParseFromString(raw)
            except DecodeError as e:  # the checksum matched, so these bytes are what the writer meant
                raise ValueError(f"{files[0]}: record at byte {pos} is not a W&B Record ({e})") from e
            kind = rec.WhichOneof("record_type")
            if kind == "history":
                history.append({key(i): val(i) for i in rec.history.item})
            elif kind == "run":  # the config given to wandb.init travels in the run record
                config.update({key(i): val(i) for i in rec.run.config.update})
            elif kind == "config":
                config.update({key(i): val(i) for i in rec.config.update})
            elif kind == "summary":
                summary.update({key(i): val(i) for i in rec.summary.update})
            elif kind == "exit":
                finished = True
    except _Tail:
        complete = False
    return {"history": history, "config": config, "summary": summary, "finished": finished and complete}
