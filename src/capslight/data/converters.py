"""Converters of posed image collections to shards: CAPS-preprocessed MegaDepth, COLMAP models, pairs files.

All converters write through :func:`capslight.data.shard_build.write_pair_shards`: pairs are split into shards of
``pairs_per_shard`` pairs, each shard holding only the images its pairs use, written atomically. Each shard carries a
fingerprint of what went into it (the pairs, every image's bytes as stored, K, pose and depth, the converter's
version and options): a rerun skips a shard whose fingerprint matches (so an interrupted conversion resumes), rebuilds
one whose input changed, refuses to overwrite a shard made from another source (naming both), and removes the shards
of an earlier run of the same source that the new run no longer produces.

Pixel conventions: capslight puts the origin at the centre of the top-left pixel. COLMAP (and so MegaDepth, which
comes from COLMAP) measures the principal point from the top-left *corner*, so those converters subtract
``pixel_offset = 0.5`` from ``cx, cy``. SuperGlue pairs files are taken as they are (``pixel_offset = 0``).
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from capslight.data.pairs_file import read_pairs_file
from capslight.data.shard_build import ImageRecord, write_pair_shards
from capslight.data.shards import decode_image, encode_image, rotation_angle_deg, validate_intrinsics
from capslight.data.transforms import scale_intrinsics
from capslight.geometry import relative_pose

__all__ = [
    "covisible_pairs",
    "load_image_record",
    "read_megadepth_img_cam",
    "read_megadepth_pairs",
    "convert_megadepth",
    "convert_colmap",
    "convert_pairs_file",
]

log = logging.getLogger(__name__)


def load_image_record(
    path: Path,
    name: str,
    scene: str,
    K: np.ndarray,
    T_w2c: np.ndarray,
    max_size: int | None = None,
    depth: np.ndarray | None = None,
) -> ImageRecord:
    """Read an image file; keep its bytes when it is JPEG/PNG and needs no resizing, else re-encode.

    With ``max_size``, an image whose longer side exceeds it is resized (area interpolation) and ``K`` scaled
    (``f' = f s``, ``c' = (c + 0.5) s - 0.5``); ``depth`` is resized with nearest neighbour.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"image not found: {path}")
    data = path.read_bytes()
    img = decode_image(data)
    if img is None:
        raise ValueError(f"cannot decode image {path}")
    h, w = img.shape[:2]
    K = np.asarray(K, np.float64)
    bad_k = validate_intrinsics(K, w, h)
    if bad_k:
        raise ValueError(f"image {path}: {bad_k}")
    if depth is not None and depth.ndim != 2:
        raise ValueError(f"image {path}: depth must be (H, W); got shape {depth.shape}")
    if depth is not None and depth.shape != (h, w):
        # A depth map at another resolution of the same view is resampled; another aspect ratio is another image.
        if abs(depth.shape[0] / h - depth.shape[1] / w) > 0.01 * max(depth.shape[0] / h, depth.shape[1] / w):
            raise ValueError(f"image {path}: depth shape {depth.shape} does not match the image's {h}x{w} "
                             "(another aspect ratio: not this image's depth)")
        depth = cv2.resize(depth.astype(np.float32), (w, h), interpolation=cv2.INTER_NEAREST)
    is_std = data[:3] == b"\xff\xd8\xff" or data[:8] == b"\x89PNG\r\n\x1a\n"
    if max_size is not None and max(h, w) > max_size:
        s = max_size / max(h, w)
        nw, nh = max(1, round(w * s)), max(1, round(h * s))
        img = cv2.resize(img, (nw, nh), interpolation=cv2.INTER_AREA)
        K = scale_intrinsics(K, nw / w, nh / h)
        if depth is not None:
            depth = cv2.resize(depth.astype(np.float32), (nw, nh), interpolation=cv2.INTER_NEAREST)
        data = encode_image(img, "jpeg")
    elif not is_std:
        data = encode_image(img, "png")  # e.g. PPM: stored losslessly in a format every decoder reads
    return ImageRecord(name=name, scene=scene, data=data, K=K, T_w2c=np.asarray(T_w2c, np.float64), depth=depth)


# -- MegaDepth (CAPS preprocessed layout) ----------------------------------------------------------------------------
def read_megadepth_img_cam(path: Path, pixel_offset: float = 0.5) -> dict[str, dict]:
    """``img_cam.txt``: ``name w h fx fy cx cy R(9, row-major) t(3)`` per line (world-to-camera ``X_c = R X + t``).

    Returns ``{name: {"K", "T_w2c", "width", "height"}}``; a malformed line raises ValueError naming file:line.
    """
    path = Path(path)
    cams = {}
    for lineno, line in enumerate(path.read_text().splitlines(), start=1):
        f = line.split()
        if not f or f[0].startswith("#"):
            continue
        if len(f) != 19:
            raise ValueError(f"{path}:{lineno}: expected 19 fields (name w h fx fy cx cy R[9] t[3]), got {len(f)}")
        try:
            w, h = int(float(f[1])), int(float(f[2]))
            fx, fy, cx, cy = (float(v) for v in f[3:7])
            R = np.array([float(v) for v in f[7:16]]).reshape(3, 3)
            t = np.array([float(v) for v in f[16:19]])
        except ValueError as e:
            raise ValueError(f"{path}:{lineno}: non-numeric value ({e})") from None
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, t
        K = np.array([[fx, 0, cx - pixel_offset], [0, fy, cy - pixel_offset], [0, 0, 1]])
        if not (np.isfinite(K).all() and np.isfinite(T).all()):
            raise ValueError(f"{path}:{lineno}: non-finite camera")
        cams[f[0]] = {"K": K, "T_w2c": T, "width": w, "height": h}
    return cams


def read_megadepth_pairs(path: Path) -> list[tuple[str, str, float]]:
    """``pairs.txt``: ``name0 name1 [extra columns]`` per line (assumed; documented in docs/data-format.md).

    A numeric third column in [0, 1] is kept as the pair's overlap; other extra columns are ignored.
    """
    path = Path(path)
    out = []
    for lineno, line in enumerate(path.read_text().splitlines(), start=1):
        f = line.split()
        if not f or f[0].startswith("#"):
            continue
        if len(f) < 2:
            raise ValueError(f"{path}:{lineno}: expected at least two image names, got {len(f)} field(s)")
        ov = -1.0
        if len(f) >= 3:
            try:
                v = float(f[2])
                ov = v if 0 <= v <= 1 else -1.0
            except ValueError:
                pass
        out.append((f[0], f[1], ov))
    return out


def _megadepth_depth(aligned: Path, name: str) -> np.ndarray | None:
    p = aligned / "depths" / (Path(name).stem + ".h5")
    if not p.is_file():
        return None
    import h5py

    with h5py.File(p, "r") as f:
        if "depth" not in f:
            raise ValueError(f"{p}: no 'depth' dataset")
        return np.asarray(f["depth"][()], np.float32)


def convert_megadepth(
    root: str | Path,
    out: str | Path,
    max_size: int | None = None,
    max_rotation_deg: float | None = 80.0,
    num_keypoints: int = 1024,
    pairs_per_shard: int = 1000,
    scenes: Sequence[str] | None = None,
    pixel_offset: float = 0.5,
    progress: bool = True,
) -> dict:
    """``root/<scene>/dense*/aligned/{images/, img_cam.txt, pairs.txt}`` -> ``out/<scene>_<dense>_<k>.h5``.

    Pairs with a relative rotation above ``max_rotation_deg`` are dropped (the paper: 80 degrees). Optional depth
    maps ``aligned/depths/<stem>.h5`` (dataset ``depth``) are stored when present. Returns counts.
    """
    root, out = Path(root), Path(out)
    dirs = sorted(root.glob("*/dense*/aligned"))
    if scenes is not None:
        dirs = [d for d in dirs if d.parent.parent.name in set(scenes)]
    if not dirs:
        raise ValueError(f"no <scene>/dense*/aligned folders under {root}")
    stats = {"scenes": 0, "pairs": 0, "dropped_rotation": 0, "dropped_missing": 0, "dropped_degenerate": [],
             "shards": []}
    for aligned in dirs:
        scene = f"{aligned.parent.parent.name}_{aligned.parent.name}"
        for req in ("img_cam.txt", "pairs.txt", "images"):
            if not (aligned / req).exists():
                raise ValueError(f"{aligned}: missing {req}")
        cams = read_megadepth_img_cam(aligned / "img_cam.txt", pixel_offset)
        pairs = []
        for a, b, ov in read_megadepth_pairs(aligned / "pairs.txt"):
            if a not in cams or b not in cams:
                stats["dropped_missing"] += 1
                continue
            R = cams[b]["T_w2c"][:3, :3] @ cams[a]["T_w2c"][:3, :3].T
            if max_rotation_deg is not None and rotation_angle_deg(R) > max_rotation_deg:
                stats["dropped_rotation"] += 1
                continue
            pairs.append((a, b, ov))

        def load(name: str, aligned=aligned, cams=cams, scene=scene) -> ImageRecord:
            c = cams[name]
            return load_image_record(aligned / "images" / name, name, scene, c["K"], c["T_w2c"], max_size,
                                     depth=_megadepth_depth(aligned, name))

        n_dropped = len(stats["dropped_degenerate"])
        if pairs:
            stats["shards"] += write_pair_shards(
                out, scene, pairs, load, pairs_per_shard, num_keypoints,
                attrs={"source": "megadepth", "scene": scene}, progress=progress,
                source_id=str(aligned.resolve()),
                options={"max_size": max_size, "max_rotation_deg": max_rotation_deg, "pixel_offset": pixel_offset},
                dropped=stats["dropped_degenerate"])
        stats["scenes"] += 1
        stats["pairs"] += len(pairs) - (len(stats["dropped_degenerate"]) - n_dropped)
    return stats


# -- COLMAP ----------------------------------------------------------------------------------------------------------
def covisible_pairs(
    points: dict[int, set[int]],
    R_w2c: dict[int, np.ndarray],
    min_shared: int = 30,
    min_rotation_deg: float = 0.0,
    max_rotation_deg: float | None = None,
) -> list[dict]:
    """Image pairs of an SfM model that share at least ``min_shared`` 3D points, relative rotation in the range.

    ``points[i]``: the 3D point ids image ``i`` observes; ``R_w2c[i]``: its world-to-camera rotation ``(3, 3)``.
    Returns dicts ``{"a", "b" (image ids, a < b), "shared", "overlap" (shared / the fewer points of the two),
    "rotation_deg"}``, most shared first (ties by ids), so a caller's cut keeps the best-connected pairs.
    """
    ids = sorted(points)
    cand = []
    for n, a in enumerate(ids):
        for b in ids[n + 1 :]:
            shared = len(points[a] & points[b])
            if shared < max(1, min_shared):
                continue
            rot = rotation_angle_deg(R_w2c[b] @ R_w2c[a].T)
            if rot < min_rotation_deg or (max_rotation_deg is not None and rot > max_rotation_deg):
                continue
            cand.append({"a": a, "b": b, "shared": shared, "rotation_deg": rot,
                         "overlap": shared / max(1, min(len(points[a]), len(points[b])))})
    cand.sort(key=lambda c: (-c["shared"], c["a"], c["b"]))
    return cand


def convert_colmap(
    model: str | Path,
    images: str | Path,
    out: str | Path,
    scene: str | None = None,
    min_shared: int = 50,
    max_pairs: int | None = None,
    max_size: int | None = None,
    max_rotation_deg: float | None = None,
    num_keypoints: int = 1024,
    pairs_per_shard: int = 1000,
    pixel_offset: float = 0.5,
    progress: bool = True,
) -> dict:
    """A COLMAP sparse model (read with pycolmap) + its image folder -> ``out/<scene>_<k>.h5``.

    Pairs are the image pairs sharing at least ``min_shared`` 3D points; overlap = shared / min(points of
    either image); the ``max_pairs`` with most shared points are kept. Distortion parameters of non-pinhole
    camera models are ignored with a warning (undistort the model first for exact geometry).
    """
    import pycolmap

    model, images, out = Path(model), Path(images), Path(out)
    if not model.is_dir():
        raise ValueError(f"COLMAP model folder not found: {model}")
    rec = pycolmap.Reconstruction(str(model))
    scene = scene or model.resolve().parent.name or "colmap"
    cams: dict[int, dict] = {}
    pts: dict[int, set[int]] = {}
    warned = set()
    for iid, im in rec.images.items():
        if not im.has_pose:
            continue
        cam = rec.cameras[im.camera_id]
        if cam.model_name not in ("PINHOLE", "SIMPLE_PINHOLE") and cam.model_name not in warned:
            warned.add(cam.model_name)
            log.warning("camera model %s: distortion is ignored", cam.model_name)
        K = np.asarray(cam.calibration_matrix(), np.float64).copy()
        K[0, 2] -= pixel_offset
        K[1, 2] -= pixel_offset
        T = np.eye(4)
        T[:3, :] = np.asarray(im.cam_from_world().matrix(), np.float64)
        cams[iid] = {"name": im.name, "K": K, "T_w2c": T}
        pts[iid] = {int(p.point3D_id) for p in im.points2D if p.has_point3D()}
    cand = covisible_pairs(pts, {i: c["T_w2c"][:3, :3] for i, c in cams.items()}, min_shared,
                           max_rotation_deg=max_rotation_deg)
    if max_pairs is not None:
        cand = cand[:max_pairs]
    pairs = [(str(c["a"]), str(c["b"]), c["overlap"]) for c in cand]

    def load(key: str) -> ImageRecord:
        c = cams[int(key)]
        return load_image_record(images / c["name"], c["name"], scene, c["K"], c["T_w2c"], max_size)

    dropped: list[str] = []
    shards = write_pair_shards(
        out, scene, pairs, load, pairs_per_shard, num_keypoints, attrs={"source": "colmap", "scene": scene},
        progress=progress, source_id=str(model.resolve()),
        options={"min_shared": min_shared, "max_pairs": max_pairs, "max_size": max_size,
                 "max_rotation_deg": max_rotation_deg, "pixel_offset": pixel_offset}, dropped=dropped) if pairs else []
    return {"images": len(cams), "pairs": len(pairs) - len(dropped), "dropped_degenerate": dropped, "shards": shards}


# -- SuperGlue pairs file ----------------------------------------------------------------------------------------
def _chain_poses(records) -> tuple[dict[str, np.ndarray], list[int]]:
    """World-to-camera poses from relative ones by a breadth-first walk (world = the first image of each
    connected component); returns the poses and the indices of records inconsistent with them."""
    adj: dict[str, list[tuple[str, np.ndarray]]] = {}
    for r in records:
        adj.setdefault(r.name0, []).append((r.name1, r.T_0to1))
        adj.setdefault(r.name1, []).append((r.name0, np.linalg.inv(r.T_0to1)))
    poses: dict[str, np.ndarray] = {}
    for start in adj:
        if start in poses:
            continue
        poses[start] = np.eye(4)
        q = deque([start])
        while q:
            a = q.popleft()
            for b, T_ab in adj[a]:
                if b not in poses:
                    poses[b] = T_ab @ poses[a]
                    q.append(b)
    bad = []
    for i, r in enumerate(records):
        T = relative_pose(poses[r.name0], poses[r.name1])
        dR = rotation_angle_deg(T[:3, :3] @ r.T_0to1[:3, :3].T)
        dt = np.linalg.norm(T[:3, 3] - r.T_0to1[:3, 3]) / max(1e-9, np.linalg.norm(r.T_0to1[:3, 3]))
        if dR > 1e-3 or dt > 1e-4:
            bad.append(i)
    return poses, bad


def convert_pairs_file(
    pairs: str | Path,
    images: str | Path,
    out: str | Path,
    scene: str | None = None,
    max_size: int | None = None,
    num_keypoints: int = 1024,
    pairs_per_shard: int = 1000,
    progress: bool = True,
) -> dict:
    """A SuperGlue pairs file + image folder (an evaluation set) -> ``out/<scene>_<pairs file stem>_<k>.h5``.

    ``scene`` defaults to the name of the folder holding the pairs file (resolved, so a relative path works); the
    pairs file's stem is part of the shard name, so two pairs files of one folder do not collide.

    Absolute poses are chained from the relative ones; a pair inconsistent with the chain (a file whose poses do
    not come from one model) gets its own copy of image 1 posed so that its ``T_0to1`` holds exactly. EXIF
    rotations other than 0 are rejected (rotate the images first).
    """
    pairs, images, out = Path(pairs), Path(images), Path(out)
    recs = read_pairs_file(pairs)
    if not recs:
        raise ValueError(f"{pairs}: no pairs")
    for i, r in enumerate(recs):
        if r.rot0 or r.rot1:
            raise ValueError(f"{pairs}: pair {i} ({r.name0}, {r.name1}) has an EXIF rotation; only 0 is supported")
    scene = scene or pairs.resolve().parent.name or "pairs"
    Ks: dict[str, np.ndarray] = {}
    for r in recs:
        for n, K in ((r.name0, r.K0), (r.name1, r.K1)):
            if n in Ks and not np.allclose(Ks[n], K, rtol=1e-6, atol=1e-6):
                raise ValueError(f"{pairs}: image {n} appears with two different intrinsics")
            Ks.setdefault(n, K)
    poses, bad = _chain_poses(recs)
    keyed: dict[str, tuple[str, np.ndarray]] = {n: (n, T) for n, T in poses.items()}
    out_pairs = []
    for i, r in enumerate(recs):
        b = r.name1
        if i in set(bad):
            b = f"{r.name1}#pair{i}"
            keyed[b] = (r.name1, r.T_0to1 @ poses[r.name0])
        out_pairs.append((r.name0, b, -1.0))

    def load(key: str) -> ImageRecord:
        name, T = keyed[key]
        try:
            return load_image_record(images / name, name, scene, Ks[name], T, max_size)
        except ValueError as e:
            raise ValueError(f"{pairs}: {e}") from e

    dropped: list[str] = []
    shards = write_pair_shards(out, f"{scene}_{pairs.stem}", out_pairs, load, pairs_per_shard, num_keypoints,
                               attrs={"source": "pairs_file", "scene": scene}, progress=progress,
                               source_id=str(pairs.resolve()), options={"max_size": max_size}, dropped=dropped)
    return {"pairs": len(out_pairs) - len(dropped), "images": len(keyed), "inconsistent": len(bad),
            "dropped_degenerate": dropped, "shards": shards}
