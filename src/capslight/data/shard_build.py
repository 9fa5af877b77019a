"""Resumable, fingerprinted shard builds: the rules that ``capslight-data synth``, the converters and ``photos`` share.

A build writes its shards one at a time (each atomically, :class:`~capslight.data.shards.ShardWriter`), and every
shard carries ``attrs["fingerprint"]``, a sha256 of everything its content is a pure function of (:func:`fingerprint`).
Run again into the same folder, a build

* skips a shard already there with the same fingerprint, so an interrupted build resumes (:func:`is_finished`);
* rebuilds one whose fingerprint differs; a strict build (the converters, ``photos``) first refuses a file at that
  name that is no capslight shard, or a shard made from another source, naming the file and both sources;
* removes the shards of an earlier run that it no longer produces, when they are its own (:func:`remove_stale`):
  a file that is no capslight shard is never touched; another source's shard is kept (synth) or refused, naming it
  (strict);
* brackets the whole build, when it writes a manifest (synth), with :func:`begin_manifest_build` and
  :func:`finish_manifest_build`: the marker ``.building`` first, the manifest ``.complete`` (every shard with its
  fingerprint) last, so that readers refuse the shards of an unfinished build.

Which shards are a build's own is an :class:`Owner`: a shard attribute naming the source and this build's value of it.

:func:`write_pair_shards` writes a list of image pairs to numbered shards under these rules: every converter and
``photos`` go through it.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from capslight.data.folder_lock import exclusive_lock
from capslight.data.shards import (
    BUILDING_MARKER,
    FORMAT_VERSION,
    ShardError,
    ShardReader,
    ShardWriter,
    decode_image,
    is_capslight_shard,
    validate_pair,
    write_manifest,
)
from capslight.keypoints.sift import detect_sift

__all__ = [
    "CONVERTER_VERSION",
    "MANIFEST",
    "Owner",
    "fingerprint",
    "shard_path",
    "shard_lock_path",
    "numbered_shards",
    "is_finished",
    "remove_stale",
    "begin_manifest_build",
    "finish_manifest_build",
    "ImageRecord",
    "write_pair_shards",
]

log = logging.getLogger(__name__)

CONVERTER_VERSION = 2  # part of every pair shard's fingerprint (write_pair_shards): bump when its output changes
MANIFEST = ".complete"  # a manifest build's manifest, in its output folder


@dataclass(frozen=True)
class Owner:
    """The shards a build may replace or delete: those whose attribute ``attr`` is ``value``.

    A shard that cannot be read counts as having no such attribute (``None``), so a build whose ``value`` is None
    owns it. ``strict``: a file at one of the build's shard names that is no capslight shard, or there or among the
    stale shards a shard of another owner, is refused (``ValueError`` naming it). Not strict (synth, whose shard
    names under ``out/<split>/`` are its own): such a file at a shard name is overwritten, another owner's stale
    shard is kept.
    """

    attr: str
    value: str | None
    strict: bool = True

    def of(self, attrs: dict[str, Any] | None) -> str | None:
        """The owner named by a shard's attributes (None: unreadable shard or no such attribute)."""
        v = None if attrs is None else attrs.get(self.attr)
        return None if v is None else str(v)


def fingerprint(doc: Any, *parts: Any) -> str:
    """sha256 hex of ``doc`` and then of each of ``parts``, each as JSON (sorted keys, other types as ``str``)."""
    h = hashlib.sha256()
    for x in (doc, *parts):
        h.update(json.dumps(x, sort_keys=True, default=str).encode())
    return h.hexdigest()


def shard_path(folder: str | Path, name: str, k: int) -> Path:
    """The ``k``-th shard of a build named ``name``: ``folder/<name>_<k:03d>.h5``."""
    return Path(folder) / f"{name}_{k:03d}.h5"


def numbered_shards(folder: str | Path, name: str, start: int = 0) -> list[Path]:
    """The files ``folder/<name>_<k>.h5`` (``k`` of three or more digits) with ``k >= start``, sorted by name."""
    pat = re.compile(re.escape(name) + r"_(\d{3,})\.h5")
    out = []
    for p in sorted(Path(folder).glob(f"{name}_*.h5")):
        m = pat.fullmatch(p.name)
        if m and int(m.group(1)) >= start:
            out.append(p)
    return out


def _attrs(path: Path) -> dict[str, Any]:
    """The attributes of the shard at ``path``, without the build checks; raises :class:`ShardError`."""
    r = ShardReader(path, check_build=False)
    try:
        return r.attrs
    finally:
        r.close()


def is_finished(path: str | Path, fp: str, owner: Owner) -> bool:
    """Whether ``path`` already holds the shard whose fingerprint is ``fp`` (skip it); False: (re)build it.

    A strict ``owner`` refuses (``ValueError`` naming the file) a file that is no capslight shard, and a shard whose
    owner is another (naming both).
    """
    path = Path(path)
    if not path.exists():
        return False
    if not is_capslight_shard(path):
        if owner.strict:
            raise ValueError(f"{path} exists and is not a capslight shard: not overwriting it (choose another out=)")
        return False
    try:
        attrs = _attrs(path)
    except ShardError as e:
        log.warning("%s: unreadable earlier shard (%s): rebuilding it", path, e)
        return False
    if attrs.get("fingerprint") == fp:
        return True
    other = owner.of(attrs)
    if owner.strict and owner.value is not None and other is not None and other != owner.value:
        raise ValueError(f"{path} was made from {other}, not from {owner.value}: two inputs map to the same shard "
                         "name; pass another out= or scene=")
    log.info("%s: its input or settings changed since it was written: rebuilding it", path)
    return False


def remove_stale(candidates: Iterable[str | Path], owner: Owner) -> int:
    """Delete those of ``candidates`` (shard files this run does not produce) that are ``owner``'s; returns how many.

    Files that are no capslight shards are never touched. A shard of another owner is kept, or with a strict
    ``owner`` refused: ``ValueError`` naming it and both owners (the candidates before it are already removed).
    """
    removed = 0
    for p in map(Path, candidates):
        if not is_capslight_shard(p):
            continue
        try:
            other = owner.of(_attrs(p))
        except ShardError:
            other = None
        if other == owner.value:
            log.info("%s: removing a shard of an earlier run of this source that this run does not produce", p)
            p.unlink()
            removed += 1
        elif owner.strict:  # another source's shard: never deleted, and never silently trained on beside this run's
            raise ValueError(f"{p}: a shard of another source ({other!r}, this run: {owner.value!r}) sits where this "
                             "run writes its shards; move it away or write to another folder")
    return removed


def begin_manifest_build(out: Path, builder: str) -> None:
    """Mark ``out`` as being built by ``builder``: its manifest removed, :data:`BUILDING_MARKER` written (readers
    refuse the shards of a folder in this state until :func:`finish_manifest_build`)."""
    (out / MANIFEST).unlink(missing_ok=True)
    (out / BUILDING_MARKER).write_text(f"{builder} is building this folder (or was killed)\n")


def finish_manifest_build(out: Path, shards: dict[str, str], **summary: Any) -> None:
    """Write the manifest ``out/.complete`` (``shards``: path relative to ``out`` -> fingerprint, and ``summary``),
    then remove :data:`BUILDING_MARKER`."""
    write_manifest(out / MANIFEST, shards, **summary)
    (out / BUILDING_MARKER).unlink(missing_ok=True)


# -- shards of image pairs (the converters, photos) -----------------------------------------------------------------
@dataclass
class ImageRecord:
    """What a shard stores of one image (before SIFT): bytes as stored, K ``(3, 3)`` of those bytes, pose ``(4, 4)``
    world-to-camera, optional depth ``(H, W)``."""

    name: str
    scene: str
    data: bytes
    K: np.ndarray
    T_w2c: np.ndarray
    depth: np.ndarray | None = None


def _record_digest(rec: ImageRecord) -> str:
    """sha256 of everything a shard stores of an image before SIFT (bytes as stored, K, pose, depth)."""
    h = hashlib.sha256()
    h.update(json.dumps([rec.name, rec.scene]).encode())
    h.update(rec.data)
    h.update(np.ascontiguousarray(rec.K, np.float64).tobytes())
    h.update(np.ascontiguousarray(rec.T_w2c, np.float64).tobytes())
    if rec.depth is not None:
        d = np.ascontiguousarray(rec.depth, np.float32)
        h.update(repr(d.shape).encode())
        h.update(d.tobytes())
    return h.hexdigest()


def shard_lock_path(out: Path, name: str) -> Path:
    """The lock file that a writer of ``out/<name>_*.h5`` holds (:func:`capslight.data.folder_lock.exclusive_lock`).

    It lives in the system's temp folder, keyed by the resolved folder and name, not in ``out``: a shard folder holds
    only shards (``capslight-data corpus`` refuses a file it did not place in ``train/`` or ``val/``). So the lock
    keeps out a second writer on the same machine, not one on another host sharing the folder.
    """
    import tempfile

    key = hashlib.sha256(f"{Path(out).resolve()}\0{name}".encode()).hexdigest()[:24]
    folder = Path(tempfile.gettempdir()) / "capslight-locks"
    if not folder.is_dir():
        folder.mkdir(exist_ok=True)
        with contextlib.suppress(OSError):  # shared by every user of the machine, like /tmp itself
            folder.chmod(0o1777)
    return folder / f"shards-{key}.lock"


def write_pair_shards(
    out: Path,
    name: str,
    pairs: Sequence[tuple[str, str, float]],
    load: Callable[[str], ImageRecord],
    pairs_per_shard: int = 1000,
    num_keypoints: int = 1024,
    attrs: dict | None = None,
    progress: bool = True,
    *,
    source_id: str | None = None,
    options: dict | None = None,
    dropped: list[str] | None = None,
) -> list[Path]:
    """Write ``out/<name>_<k>.h5`` shards of ``pairs`` = ``(image key 0, image key 1, overlap)``.

    ``load(key)`` returns the :class:`ImageRecord`. A pair that ``capslight-data check`` would refuse (an image with
    itself, or two views without baseline, e.g. a photo and its byte-identical copy: :func:`validate_pair`) is
    dropped with a warning naming its images, and listed in ``dropped`` when a list is given; the other pairs are
    written. Each shard's ``attrs["fingerprint"]`` hashes its pairs, the records of its images, ``num_keypoints``,
    ``attrs``, ``options`` (the caller's settings) and :data:`CONVERTER_VERSION`; a shard already there with the same
    fingerprint is skipped (its images are read to fingerprint them, SIFT is not rerun), one with another is rebuilt
    unless it came from another ``source_id`` (refused with a message naming both). Shards ``<name>_<k>.h5`` of the
    same source beyond the ones this run writes are removed (one of another source is refused, naming it). A second
    writer of the same ``out/<name>_*.h5`` on this machine, while one writes, is refused with a ``ValueError`` naming
    the first (:func:`shard_lock_path`). Returns the shard paths.
    """
    from tqdm.auto import tqdm

    out = Path(out)
    owner = Owner("source_id", source_id, strict=True)
    paths = []
    settings = {"converter_version": CONVERTER_VERSION, "format_version": FORMAT_VERSION,
                "num_keypoints": int(num_keypoints), "attrs": attrs or {}, "options": options or {}}
    digests: dict[str, str] = {}
    posed: dict[str, tuple[str, np.ndarray]] = {}  # key -> (image name, T_w2c): what the pair rules need
    for a, b, _ in pairs:
        for key in (a, b):
            if key not in digests:
                rec = load(key)
                digests[key] = _record_digest(rec)
                posed[key] = (rec.name, rec.T_w2c)
    kept, bad = [], []
    for a, b, overlap in pairs:
        why = "a self pair (an image with itself)" if a == b else validate_pair(0, 1, 2, posed[a][1], posed[b][1])
        if why:
            bad.append(f"{posed[a][0]} - {posed[b][0]}: {why}")
        else:
            kept.append((a, b, overlap))
    if bad:
        log.warning("%s: dropped %d of %d pair(s) that check would refuse: %s", name, len(bad), len(pairs),
                    "; ".join(bad))
        if dropped is not None:
            dropped.extend(bad)
    pairs = kept
    chunks = [pairs[i : i + pairs_per_shard] for i in range(0, len(pairs), pairs_per_shard)]
    out.mkdir(parents=True, exist_ok=True)
    # one writer at a time of these shards (two would write, skip and remove each other's); other names may be
    # written into the same folder at once
    with exclusive_lock(shard_lock_path(out, name), f"{out}/{name}_*.h5 are being written by another conversion"):
        for k, chunk in enumerate(tqdm(chunks, desc=name, unit="shard", disable=not progress or len(chunks) < 2)):
            path = shard_path(out, name, k)
            paths.append(path)
            fp = fingerprint(settings, *([digests[a], digests[b], float(overlap)] for a, b, overlap in chunk))
            if is_finished(path, fp, owner):
                continue
            shard_attrs = {**(attrs or {}), "fingerprint": fp, "converter_version": CONVERTER_VERSION,
                           "options": json.dumps(options or {}, sort_keys=True, default=str)}
            if source_id is not None:
                shard_attrs["source_id"] = source_id
            with ShardWriter(path, attrs=shard_attrs) as w:
                index: dict[str, int] = {}
                for a, b, overlap in chunk:
                    for key in (a, b):
                        if key not in index:
                            rec = load(key)
                            img = decode_image(rec.data)
                            kp = detect_sift(img, num_keypoints) if num_keypoints > 0 else None
                            index[key] = w.add_image(rec.data, rec.K, rec.T_w2c, name=rec.name, scene=rec.scene,
                                                     depth=rec.depth, keypoints=kp)
                    w.add_pair(index[a], index[b], overlap=overlap)
        remove_stale(numbered_shards(out, name, start=len(chunks)), owner)
    return paths
