"""Shard validation (``capslight-data check``) and summaries (``capslight-data info``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from capslight.data.shards import FORMAT_NAME, FORMAT_VERSION, ShardError, ShardReader
from capslight.geometry import relative_pose

__all__ = ["check_shard", "shard_info"]

_REQUIRED = ("images/name", "images/scene", "images/width", "images/height", "images/K", "images/T_w2c",
             "images/has_depth", "images/has_keypoints", "pairs/image0", "pairs/image1", "pairs/scene",
             "pairs/rotation_deg", "pairs/overlap", "scenes/name")


def check_shard(path: str | Path, decode: bool = True) -> list[tuple[str, str]]:
    """Validate one shard; returns ``[(key, problem)]`` (empty when the shard is good).

    Checks: opens as HDF5, format name and version, every required key, image payloads decode to the stored
    size, K finite with positive focal lengths, poses finite with orthonormal rotations, pairs reference valid
    images and have a non-degenerate baseline (a pure rotation has no epipolar geometry).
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
        if f.attrs.get("format") != FORMAT_NAME or int(f.attrs.get("format_version", -1)) != FORMAT_VERSION:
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
            return [("images", f"read failed ({e})")]
        for name, arr, shape in (("images/K", K, (n, 3, 3)), ("images/T_w2c", T, (n, 4, 4)),
                                 ("images/width", wh, (n, 2))):
            if arr.shape != shape:
                problems.append((name, f"shape {arr.shape} != {shape}"))
        if problems:
            return problems
        for j in range(n):
            if not np.isfinite(K[j]).all() or K[j, 0, 0] <= 0 or K[j, 1, 1] <= 0:
                problems.append((f"images/K[{j}]", "non-finite or non-positive focal length"))
            R = T[j, :3, :3]
            if not np.isfinite(T[j]).all():
                problems.append((f"images/T_w2c[{j}]", "non-finite pose"))
            elif np.abs(R @ R.T - np.eye(3)).max() > 1e-4 or np.linalg.det(R) < 0:
                problems.append((f"images/T_w2c[{j}]", "rotation is not orthonormal"))
            key = f"encoded/{j:06d}"
            if key not in f:
                problems.append((key, "missing key"))
            elif decode:
                try:
                    img = r.image(j)
                    if img.shape[1] != wh[j, 0] or img.shape[0] != wh[j, 1]:
                        problems.append((key, f"decoded size {img.shape[1]}x{img.shape[0]} != stored "
                                              f"{wh[j, 0]}x{wh[j, 1]}"))
                except ShardError as e:
                    problems.append((e.key, "not decodable"))
            if has_d[j] and f"depth/{j:06d}" not in f:
                problems.append((f"depth/{j:06d}", "missing key"))
            if has_k[j] and f"keypoints/{j:06d}" not in f:
                problems.append((f"keypoints/{j:06d}", "missing key"))
        for i, (a, b) in enumerate(zip(p0, p1)):
            if not (0 <= a < n and 0 <= b < n) or a == b:
                problems.append((f"pairs[{i}]", f"bad image indices ({a}, {b})"))
                continue
            if not (np.isfinite(T[a]).all() and np.isfinite(T[b]).all()):
                continue  # already reported per image
            T01 = relative_pose(T[a], T[b])
            C = [np.linalg.norm(-T[x, :3, :3].T @ T[x, :3, 3]) for x in (a, b)]
            scale = max(1.0, float(np.mean(C)))
            if np.linalg.norm(T01[:3, 3]) < 1e-6 * scale:
                problems.append((f"pairs[{i}]", "degenerate baseline (no translation between the views)"))
    r.close()
    return problems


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
