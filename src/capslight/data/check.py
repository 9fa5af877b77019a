"""Shard validation (``capslight-data check``) and summaries (``capslight-data info``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from capslight.data.shards import (
    FORMAT_NAME,
    SUPPORTED_VERSIONS,
    ShardError,
    ShardReader,
    validate_depth,
    validate_intrinsics,
    validate_keypoints,
    validate_pair,
    validate_pose,
)

__all__ = ["SFM_POINTS_FORMAT", "check_path", "check_shard", "check_points", "is_sfm_points", "shard_info"]

SFM_POINTS_FORMAT = "capslight-sfm-points"  # capslight.data.photos.write_points (out/sfm/points.h5)

_REQUIRED = ("images/name", "images/scene", "images/width", "images/height", "images/K", "images/T_w2c",
             "images/has_depth", "images/has_keypoints", "pairs/image0", "pairs/image1", "pairs/scene",
             "pairs/rotation_deg", "pairs/overlap", "scenes/name")


def check_shard(path: str | Path, decode: bool = True) -> list[tuple[str, str]]:
    """Validate one shard; returns ``[(key, problem)]`` (empty when the shard is good).

    Checks: opens as HDF5, format name and version, every required key with one entry per image / pair, a
    multi-shard build's manifest lists the shard (an interrupted or stale build fails), at least one pair, every
    stored array reads back (format 2: its fletcher32 checksum holds), image payloads decode to the stored size,
    K is an intrinsics matrix of an image of that size (:func:`validate_intrinsics`), depth maps have the image's
    shape and at least one positive finite value (:func:`validate_depth`), keypoints are finite ``(M, 2)``
    (:func:`validate_keypoints`), poses are finite with orthonormal rotations (:func:`validate_pose`), pairs reference
    two different valid images and have a non-degenerate baseline (:func:`validate_pair`: a pure rotation has no
    epipolar geometry). The loader (:class:`capslight.data.dataset.PosePairDataset`) refuses a pair by the same
    functions.
    """
    import h5py

    path = Path(path)
    try:
        r = ShardReader(path)
    except ShardError as e:
        return [(e.key, str(e).split("] ", 1)[-1])]
    problems: list[tuple[str, str]] = []
    try:
        f = h5py.File(path, "r")
    except OSError as e:  # pragma: no cover - ShardReader opened it a moment ago
        return [("file", str(e))]
    with f:
        if f.attrs.get("format") != FORMAT_NAME or int(f.attrs.get("format_version", -1)) not in SUPPORTED_VERSIONS:
            problems.append(("attrs/format_version", "wrong format"))
        for k in _REQUIRED:
            if k not in f:
                problems.append((k, "missing key"))
        if problems:
            return problems
        n = r.num_images
        try:
            K = f["images/K"][()]
            T = f["images/T_w2c"][()]
            wh = np.stack([f["images/width"][()], f["images/height"][()]], 1)
            has_d = f["images/has_depth"][()]
            has_k = f["images/has_keypoints"][()]
            p0, p1 = f["pairs/image0"][()], f["pairs/image1"][()]
        except (OSError, RuntimeError, ValueError) as e:
            return [("images", f"read failed, corrupt or checksum mismatch ({e})")]
        if len(p0) == 0:
            problems.append(("pairs/image0", "the shard has no pairs"))
        for name, arr, shape in (("images/K", K, (n, 3, 3)), ("images/T_w2c", T, (n, 4, 4)),
                                 ("images/width", wh, (n, 2))):
            if arr.shape != shape:
                problems.append((name, f"shape {arr.shape} != {shape}"))
        if problems:
            return problems
        for j in range(n):
            bad_k = validate_intrinsics(K[j], int(wh[j, 0]), int(wh[j, 1]))
            if bad_k:
                problems.append((f"images/K[{j}]", bad_k))
            bad_t = validate_pose(T[j])
            if bad_t:
                problems.append((f"images/T_w2c[{j}]", bad_t))
            key = f"encoded/{j:06d}"
            if key not in f:
                problems.append((key, "missing key"))
            elif _reads(f, key, problems) is None:
                pass
            elif decode:
                try:
                    img = r.image(j)
                    if img.shape[1] != wh[j, 0] or img.shape[0] != wh[j, 1]:
                        problems.append((key, f"decoded size {img.shape[1]}x{img.shape[0]} != stored "
                                              f"{wh[j, 0]}x{wh[j, 1]}"))
                except ShardError as e:
                    problems.append((e.key, "not decodable"))
            dk, kk = f"depth/{j:06d}", f"keypoints/{j:06d}"
            if has_d[j] and dk not in f:
                problems.append((dk, "missing key"))
            elif has_d[j] and (d := _reads(f, dk, problems)) is not None:
                bad_d = validate_depth(d, int(wh[j, 1]), int(wh[j, 0]))
                if bad_d:
                    problems.append((dk, bad_d))
            if has_k[j] and kk not in f:
                problems.append((kk, "missing key"))
            elif has_k[j] and (kp := _reads(f, kk, problems)) is not None:
                bad_kp = validate_keypoints(kp)
                if bad_kp:
                    problems.append((kk, bad_kp))
        for i, (a, b) in enumerate(zip(p0, p1)):
            ok = 0 <= a < n and 0 <= b < n
            bad_p = validate_pair(a, b, n, T[a] if ok else None, T[b] if ok else None)
            if bad_p:
                problems.append((f"pairs[{i}]", bad_p))
    r.close()
    return problems


def check_points(path: str | Path) -> list[tuple[str, str]]:
    """Validate an SfM points file (``out/sfm/points.h5`` of ``capslight-data photos``); ``[(key, problem)]``.

    Checks: format name and version, the keys ``images/name``, ``obs/image``, ``obs/xy``, ``obs/point3d``, one
    ``obs/*`` entry per observation, ``obs/xy`` finite ``(O, 2)``, ``obs/image`` indices into the names, unique
    names.
    """
    import h5py

    try:
        f = h5py.File(path, "r")
    except OSError as e:
        return [("file", f"cannot open as HDF5 ({e})")]
    problems: list[tuple[str, str]] = []
    with f:
        if f.attrs.get("format") != SFM_POINTS_FORMAT:
            return [("attrs/format", f"not a capslight SfM points file (format={f.attrs.get('format')!r})")]
        if int(f.attrs.get("version", -1)) != 1:
            return [("attrs/version", f"version {f.attrs.get('version')!r} is not supported (this capslight reads 1)")]
        data = {}
        for k in ("images/name", "obs/image", "obs/xy", "obs/point3d"):
            if k not in f:
                problems.append((k, "missing key"))
                continue
            try:
                data[k] = f[k][()]
            except (OSError, RuntimeError, ValueError) as e:
                problems.append((k, f"read failed, corrupt ({e})"))
        if problems:
            return problems
    names, img, xy, pid = data["images/name"], data["obs/image"], data["obs/xy"], data["obs/point3d"]
    o = len(img)
    if xy.shape != (o, 2):
        problems.append(("obs/xy", f"shape {xy.shape} != {(o, 2)} (one (x, y) per obs/image entry)"))
    elif not np.isfinite(xy).all():
        problems.append(("obs/xy", f"{int((~np.isfinite(xy)).any(1).sum())} non-finite observation(s)"))
    if pid.shape != (o,):
        problems.append(("obs/point3d", f"shape {pid.shape} != {(o,)} (one id per obs/image entry)"))
    if img.ndim != 1 or (o and (img.min() < 0 or img.max() >= len(names))):
        problems.append(("obs/image", f"indices outside [0, {len(names)}) (the number of images/name)"))
    if len(set(names.tolist())) != len(names):
        problems.append(("images/name", "duplicate image names"))
    return problems


def check_path(path: str | Path, decode: bool = True) -> tuple[str, list[tuple[str, str]]]:
    """``(kind, problems)`` of one ``.h5`` file: an SfM points file (``kind = "sfm-points"``, :func:`check_points`)
    or else a shard (``kind = "shard"``, :func:`check_shard`)."""
    if is_sfm_points(path):
        return "sfm-points", check_points(path)
    return "shard", check_shard(path, decode=decode)


def is_sfm_points(path: str | Path) -> bool:
    """True when ``path`` is an SfM points file of ``capslight-data photos`` (its ``format`` attribute); False for
    anything else, an unreadable file included (the shard readers name it)."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return f.attrs.get("format") == SFM_POINTS_FORMAT
    except OSError:
        return False


def _reads(f, key: str, problems: list[tuple[str, str]]) -> np.ndarray | None:
    """Read a whole dataset (format 2 verifies its fletcher32 checksum); ``None`` after recording a failure under
    ``key``."""
    try:
        return np.asarray(f[key][()])
    except (OSError, RuntimeError, ValueError) as e:
        problems.append((key, f"read failed, corrupt or checksum mismatch ({e})"))
        return None


def shard_info(path: str | Path) -> dict:
    """Counts and a rotation/overlap summary of one shard."""
    path = Path(path)
    r = ShardReader(path)
    t = r.pairs_table()
    rot, ov = t["rotation_deg"], t["overlap"]
    info = {
        "shard": str(path),
        "pairs": len(r),
        "images": r.num_images,
        "scenes": len(r.scenes),
        "rotation_deg_median": float(np.median(rot)) if len(rot) else None,
        "rotation_deg_max": float(rot.max()) if len(rot) else None,
        "overlap_median": float(np.median(ov[ov >= 0])) if (ov >= 0).any() else None,
        "source": str(r.attrs.get("source", "")),
        "megabytes": round(path.stat().st_size / 2**20, 2),
    }
    r.close()
    return info
