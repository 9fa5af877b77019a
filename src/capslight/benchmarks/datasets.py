"""Dataset readers shared by the benchmarks: HPatches-layout sequences, pose pairs (SuperGlue ``pairs_with_gt.txt``
scene folders or capslight shards) and shard paths. Bad input is a ``ValueError`` naming the file (and line)."""

from __future__ import annotations

import glob
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from capslight.geometry import relative_pose
from capslight.image import read_image

__all__ = ["Sequence", "read_homography", "load_sequence", "list_sequences", "split_of", "group_by_split",
           "mean_by_split", "PoseSample", "samples_from_folder", "samples_from_shards", "pose_samples", "shard_paths",
           "pose_gt_problems", "MAX_HOMOGRAPHY_COND"]

# HPatches' homographies (translations of hundreds of pixels) have condition numbers below 1e7; a rank-deficient
# matrix written as text has 1e13 and more.
MAX_HOMOGRAPHY_COND = 1e12
_RIGID_TOL = 1e-3  # |R^T R - I| and |det R - 1|: pairs files store ~6 significant digits


@dataclass
class Sequence:
    name: str
    image_paths: list[Path]  # 1.ppm .. 6.ppm
    homographies: dict[int, np.ndarray]  # k -> H_1_k (3, 3) float64



def read_homography(path: str | Path) -> np.ndarray:
    """Read a 3x3 text matrix (``H_1_k``); ``ValueError`` naming the file (and line) when it is missing/malformed."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"homography file not found: {path}")
    rows = []
    for lineno, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            vals = [float(v) for v in line.split()]
        except ValueError as e:
            raise ValueError(f"{path}:{lineno}: not a row of numbers: {line!r}") from e
        if len(vals) != 3:
            raise ValueError(f"{path}:{lineno}: expected 3 values, got {len(vals)}")
        rows.append(vals)
    if len(rows) != 3:
        raise ValueError(f"{path}: expected 3 rows, got {len(rows)}")
    H = np.array(rows, np.float64)
    if not np.isfinite(H).all():
        raise ValueError(f"{path}: homography has non-finite values")
    # A homography is defined up to scale: test the condition number (scale-invariant), not the determinant
    # (which scales with the cube of the matrix's scale, so a valid H / 1e5 would fail and a singular 1e4 H pass).
    cond = np.linalg.cond(H)
    if not np.isfinite(cond) or cond > MAX_HOMOGRAPHY_COND:
        raise ValueError(f"{path}: homography is singular (condition number {cond:.3g} > {MAX_HOMOGRAPHY_COND:g})")
    return H



def _image_path(seq_dir: Path, i: int) -> Path:
    for ext in (".ppm", ".png", ".jpg", ".pgm"):
        p = seq_dir / f"{i}{ext}"
        if p.is_file():
            return p
    raise ValueError(f"image {i} of sequence {seq_dir} not found ({i}.ppm/.png/.jpg/.pgm)")



def load_sequence(seq_dir: str | Path) -> Sequence:
    """A sequence folder ``<seq>/1.ppm..6.ppm`` with ``H_1_2..H_1_6``; checks every file exists first."""
    seq_dir = Path(seq_dir)
    if not seq_dir.is_dir():
        raise ValueError(f"sequence folder not found: {seq_dir}")
    paths = [_image_path(seq_dir, i) for i in range(1, 7)]
    Hs = {k: read_homography(seq_dir / f"H_1_{k}") for k in range(2, 7)}
    return Sequence(seq_dir.name, paths, Hs)



def list_sequences(root: str | Path) -> list[Path]:
    """Sequence folders under ``root`` (or ``root`` itself if it is a sequence), sorted by name."""
    root = Path(root)
    if not root.is_dir():
        raise ValueError(f"benchmark.root is not a folder: {root}")
    if (root / "H_1_2").exists() or any(root.glob("1.*")):
        return [root]
    seqs = sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))
    if not seqs:
        raise ValueError(f"no HPatches sequences (folders with 1.ppm..6.ppm, H_1_k) under {root}")
    return seqs



def split_of(seq_name: str) -> str:
    """``i`` (illumination), ``v`` (viewpoint) or ``other`` from the sequence name's first letter."""
    return seq_name[0] if seq_name[:2] in ("i_", "v_") else "other"



def group_by_split(per_pair: list[dict]) -> dict[str, list[dict]]:
    """``{"overall": all, "i": ..., "v": ..., "other": ...}`` (splits with no pair are left out)."""
    groups = {"overall": per_pair}
    for s in ("i", "v", "other"):
        sel = [p for p in per_pair if p["split"] == s]
        if sel:
            groups[s] = sel
    return groups



def mean_by_split(per_pair: list[dict], key: str) -> dict[str, list[float] | float]:
    """``{split: mean of p[key] over the split's pairs}`` (a list for per-threshold values), splits of
    :func:`group_by_split` (none without pairs)."""
    return {g: np.mean([p[key] for p in sel], axis=0).tolist() for g, sel in group_by_split(per_pair).items() if sel}


@dataclass
class PoseSample:
    """One pair with ground truth; images are loaded lazily by ``load0`` / ``load1``."""

    key: str  # unique id, also the cache key of the pair
    name0: str  # cache keys of the images
    name1: str
    load0: Callable[[], np.ndarray]
    load1: Callable[[], np.ndarray]
    K0: np.ndarray
    K1: np.ndarray
    T_0to1: np.ndarray
    source0: Path | None = None  # the files the images come from (image files or the shard): the cache's identity
    source1: Path | None = None


def pose_gt_problems(K0: np.ndarray, K1: np.ndarray, T_0to1: np.ndarray) -> list[str]:
    """What makes a pair's ground truth unusable for scoring (empty when none): intrinsics without positive focal
    lengths or with a bottom row other than (0, 0, 1), a rotation that is not orthonormal with det 1, a last row of
    ``T`` other than (0, 0, 0, 1), a zero translation (its direction, which the t error measures, is undefined)."""
    out = []
    for name, K in (("K0", K0), ("K1", K1)):
        if not (K[0, 0] > 0 and K[1, 1] > 0):
            out.append(f"{name} has focal lengths fx={K[0, 0]:g}, fy={K[1, 1]:g} (must be > 0)")
        if not np.allclose(K[2], [0, 0, 1]):
            out.append(f"{name} has bottom row {K[2].tolist()} (must be [0, 0, 1])")
    R, t = T_0to1[:3, :3], T_0to1[:3, 3]
    ortho = float(np.abs(R.T @ R - np.eye(3)).max())
    det = float(np.linalg.det(R))
    if ortho > _RIGID_TOL or abs(det - 1) > _RIGID_TOL:
        out.append(f"T_0to1's rotation is not a rotation (max |R^T R - I| = {ortho:.3g}, det = {det:.4g})")
    if not np.allclose(T_0to1[3], [0, 0, 0, 1]):
        out.append(f"T_0to1 has last row {T_0to1[3].tolist()} (must be [0, 0, 0, 1])")
    if np.linalg.norm(t) < 1e-9:
        out.append("T_0to1 has zero translation (the translation direction is undefined)")
    return out


def _data_lines(path: Path) -> list[int]:
    """Line numbers of the records of a pairs file (as ``read_pairs_file`` skips blank and ``#`` lines)."""
    with path.open() as f:
        return [i for i, line in enumerate(f, start=1) if line.strip() and not line.strip().startswith("#")]



def samples_from_folder(scene_dir: str | Path) -> list[PoseSample]:
    """A folder with ``pairs_with_gt.txt`` (SuperGlue format) and ``images/``; rot != 0 is not supported."""
    from capslight.data.pairs_file import read_pairs_file

    scene_dir = Path(scene_dir)
    pairs_path = scene_dir / "pairs_with_gt.txt"
    records = read_pairs_file(pairs_path)
    lines = _data_lines(pairs_path)
    img_dir = scene_dir / "images" if (scene_dir / "images").is_dir() else scene_dir
    out = []
    for i, r in enumerate(records):
        bad = pose_gt_problems(r.K0, r.K1, r.T_0to1)
        if bad:
            raise ValueError(f"{pairs_path}:{lines[i]}: bad ground truth for pair ({r.name0}, {r.name1}): "
                             + "; ".join(bad))
        if r.rot0 or r.rot1:
            raise ValueError(f"{pairs_path}: pair {i} has an EXIF rotation ({r.rot0}, {r.rot1}); not supported")
        for n in (r.name0, r.name1):
            if not (img_dir / n).is_file():
                raise ValueError(f"{pairs_path}: pair {i} names {n!r}, which is not in {img_dir}")
        out.append(PoseSample(
            key=f"{scene_dir.name}/{r.name0}_{r.name1}".replace(".", "-"),
            name0=f"{scene_dir.name}/{r.name0}", name1=f"{scene_dir.name}/{r.name1}",
            load0=lambda p=img_dir / r.name0: read_image(p), load1=lambda p=img_dir / r.name1: read_image(p),
            K0=r.K0, K1=r.K1, T_0to1=r.T_0to1, source0=img_dir / r.name0, source1=img_dir / r.name1))
    return out



def samples_from_shards(shard_paths, max_pairs: int | None = None) -> list[PoseSample]:
    """Pairs of capslight shards (``K``, ``T_w2c`` of each image)."""
    from capslight.data.shards import ShardReader

    out = []
    for sp in shard_paths:
        r = ShardReader(sp)
        stem = Path(sp).stem
        for i in range(len(r)):
            p = r.pair(i)
            c0, c1 = r.camera(p["image0"]), r.camera(p["image1"])
            T = relative_pose(c0["T_w2c"], c1["T_w2c"])
            bad = pose_gt_problems(c0["K"], c1["K"], T)
            if bad:
                raise ValueError(f"{sp}: bad ground truth for pair {i} (images {p['image0']}, {p['image1']}): "
                                 + "; ".join(bad))
            out.append(PoseSample(
                key=f"{stem}/{i}", name0=f"{stem}/img{p['image0']}", name1=f"{stem}/img{p['image1']}",
                load0=lambda r=r, j=p["image0"]: r.image(j), load1=lambda r=r, j=p["image1"]: r.image(j),
                K0=c0["K"], K1=c1["K"], T_0to1=T, source0=Path(sp), source1=Path(sp)))
            if max_pairs is not None and len(out) >= max_pairs:
                return out
    return out



def pose_samples(root: str | Path, max_pairs: int | None = None) -> list[PoseSample]:
    """Samples from a scene folder, a folder of scene folders, a shard file, or a folder of ``*.h5`` shards."""
    root = Path(root)
    if root.is_file() and root.suffix == ".h5":
        return samples_from_shards([root], max_pairs)
    if not root.is_dir():
        raise ValueError(f"benchmark.root is neither a folder nor a .h5 shard: {root}")
    if (root / "pairs_with_gt.txt").is_file():
        s = samples_from_folder(root)
    else:
        scenes = sorted(p for p in root.iterdir() if (p / "pairs_with_gt.txt").is_file())
        shards = sorted(root.glob("*.h5"))
        if scenes:
            s = [x for d in scenes for x in samples_from_folder(d)]
        elif shards:
            return samples_from_shards(shards, max_pairs)
        else:
            raise ValueError(f"no pairs_with_gt.txt scene folders or .h5 shards under {root}")
    return s[:max_pairs] if max_pairs is not None else s



def shard_paths(root: str) -> list[str]:
    """The ``*.h5`` shards of a folder, or those a glob matches, sorted; ``ValueError`` when there are none."""
    p = Path(root)
    paths = sorted(glob.glob(str(p / "*.h5"))) if p.is_dir() else sorted(glob.glob(root))
    if not paths:
        raise ValueError(f"benchmark.root={root!r} matches no .h5 shards")
    return paths
