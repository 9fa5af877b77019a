"""SuperGlue-format pairs files: ``name0 name1 rot0 rot1 K0[9] K1[9] T_0to1[16]`` per line, row-major.

``rot`` is an EXIF rotation (multiples of 90 degrees, as an integer 0..3); ``K`` is for the image as stored;
``T_0to1`` maps camera-0 coordinates to camera-1 coordinates (``X1 = R X0 + t``). Blank lines and lines
starting with ``#`` are ignored. A pair ``(name0, name1)`` may appear once: a repeated line would be scored (or
trained on) twice, so it is refused, naming both lines.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["PairRecord", "read_pairs_file", "write_pairs_file", "NUM_FIELDS"]

NUM_FIELDS = 2 + 2 + 9 + 9 + 16  # 38


@dataclass(frozen=True)
class PairRecord:
    """One line of a pairs file. ``K0``, ``K1``: ``(3, 3)`` float64; ``T_0to1``: ``(4, 4)`` float64."""

    name0: str
    name1: str
    rot0: int
    rot1: int
    K0: np.ndarray
    K1: np.ndarray
    T_0to1: np.ndarray


def _parse_line(path: Path, lineno: int, line: str) -> PairRecord:
    fields = line.split()
    if len(fields) != NUM_FIELDS:
        raise ValueError(
            f"{path}:{lineno}: expected {NUM_FIELDS} fields (name0 name1 rot0 rot1 K0[9] K1[9] T_0to1[16]), "
            f"got {len(fields)}"
        )
    try:
        rot0, rot1 = int(fields[2]), int(fields[3])
        nums = np.array([float(v) for v in fields[4:]], dtype=np.float64)
    except ValueError as e:
        raise ValueError(f"{path}:{lineno}: non-numeric value ({e})") from None
    if not np.isfinite(nums).all():
        raise ValueError(f"{path}:{lineno}: non-finite value in K0, K1 or T_0to1")
    return PairRecord(
        name0=fields[0],
        name1=fields[1],
        rot0=rot0,
        rot1=rot1,
        K0=nums[0:9].reshape(3, 3),
        K1=nums[9:18].reshape(3, 3),
        T_0to1=nums[18:34].reshape(4, 4),
    )


def read_pairs_file(path: str | Path) -> list[PairRecord]:
    """Read a SuperGlue-format pairs file; a malformed or repeated line raises ``ValueError`` naming file and line."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"pairs file not found: {path}")
    records = []
    first: dict[tuple[str, str], int] = {}
    with path.open() as f:
        for lineno, line in enumerate(f, start=1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            r = _parse_line(path, lineno, s)
            if (r.name0, r.name1) in first:
                raise ValueError(f"{path}:{lineno}: pair ({r.name0}, {r.name1}) repeats line "
                                 f"{first[(r.name0, r.name1)]} (it would be scored twice); remove one of the lines")
            first[(r.name0, r.name1)] = lineno
            records.append(r)
    return records


def write_pairs_file(path: str | Path, records: Iterable[PairRecord]) -> None:
    """Write records in the same format (``repr``-exact floats so a round trip is lossless)."""
    lines = []
    for r in records:
        nums = np.concatenate([np.asarray(r.K0, np.float64).ravel(), np.asarray(r.K1, np.float64).ravel(),
                               np.asarray(r.T_0to1, np.float64).ravel()])
        head = [r.name0, r.name1, str(int(r.rot0)), str(int(r.rot1))]
        lines.append(" ".join(head + [repr(float(v)) for v in nums]))
    Path(path).write_text("\n".join(lines) + "\n")
