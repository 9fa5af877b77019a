"""HPatches-layout sequences and the D2-Net sparse matching protocol (mean matching accuracy, MMA).

Protocol (Dusmanu et al., D2-Net, CVPR 2019, as used by CAPS Sec. 4.1): for every sequence and k = 2..6, all
keypoints of images 1 and k, mutual nearest-neighbour matches, no ratio test; a match is correct at threshold t
when the keypoint of image 1 warped by ``H_1_k`` lies within t pixels (``<=``) of its matched keypoint in image k.
MMA at t is the per-pair fraction of correct matches averaged over pairs (a pair with no match scores 0), reported
for the ``i_`` (illumination) and ``v_`` (viewpoint) splits, the other sequences, and overall, together with the
mean number of features per image and of matches per pair.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from capslight.evaluation.keypoints import read_image

__all__ = ["Sequence", "read_homography", "load_sequence", "list_sequences", "warp_points", "match_accuracy",
           "split_of", "evaluate_hpatches", "iter_pairs"]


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
    if not np.isfinite(H).all() or abs(np.linalg.det(H)) < 1e-12:
        raise ValueError(f"{path}: homography is singular or non-finite")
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


def warp_points(xy: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Apply ``H (3, 3)`` to ``xy (N, 2)`` -> ``(N, 2)``; points mapped to infinity become ``inf``."""
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    ph = np.concatenate([xy, np.ones((len(xy), 1))], 1) @ H.T
    w = ph[:, 2:3]
    with np.errstate(divide="ignore", invalid="ignore"):
        out = ph[:, :2] / w
    out[~np.isfinite(out).all(1) | (np.abs(w[:, 0]) < 1e-12)] = np.inf
    return out


def match_accuracy(kpts0: np.ndarray, kpts1: np.ndarray, matches: np.ndarray, H: np.ndarray,
                   thresholds) -> np.ndarray:
    """Fraction of correct matches ``(T,)`` at each threshold: ``|H x0 - x1| <= t``; 0 for no matches."""
    thresholds = np.asarray(thresholds, np.float64)
    if len(matches) == 0:
        return np.zeros(len(thresholds))
    err = np.linalg.norm(warp_points(kpts0[matches[:, 0]], H) - kpts1[matches[:, 1]], axis=1)
    return (err[:, None] <= thresholds[None]).mean(0)


def iter_pairs(root: str | Path):
    """Yield ``(sequence, k)`` for every sequence under ``root`` and k = 2..6 (sequences are validated first)."""
    seqs = [load_sequence(p) for p in list_sequences(root)]
    for seq in seqs:
        for k in range(2, 7):
            yield seq, k


def evaluate_hpatches(root, method, *, thresholds=tuple(range(1, 11)), match_kwargs=None, cache=None,
                      progress: bool = True, max_sequences: int | None = None) -> dict:
    """MMA of ``method`` (a :class:`~capslight.evaluation.methods.FeatureMethod`) on the sequences under ``root``.

    Returns a dict: ``thresholds``, ``mma`` {split: [T]} for ``overall``, ``i``, ``v``, ``other`` (splits with
    pairs), ``num_features`` (mean per image), ``num_matches`` (mean per pair), ``num_pairs`` and ``per_pair``.
    """
    from capslight.evaluation.cache import NullCache
    from capslight.evaluation.matching import mutual_nn_match

    cache = cache or NullCache()
    match_kwargs = dict(match_kwargs or {})
    seqs = [load_sequence(p) for p in list_sequences(root)][:max_sequences]
    per_pair = []
    nfeat = []
    for seq in tqdm(seqs, desc=f"hpatches/{method.name}", disable=not progress):
        feats = [cache.features(f"{seq.name}/{i + 1}", lambda p=p: method.extract(read_image(p)))
                 for i, p in enumerate(seq.image_paths)]
        nfeat += [len(f["keypoints"]) for f in feats]
        for k in range(2, 7):
            f0, f1 = feats[0], feats[k - 1]
            m = cache.matches(f"{seq.name}/1_{k}", lambda f0=f0, f1=f1: mutual_nn_match(
                f0["descriptors"], f1["descriptors"], **match_kwargs).indices)
            acc = match_accuracy(f0["keypoints"], f1["keypoints"], m, seq.homographies[k], thresholds)
            per_pair.append({"sequence": seq.name, "k": k, "split": split_of(seq.name),
                             "num_matches": int(len(m)), "accuracy": acc.tolist()})
    return summarize_mma(per_pair, thresholds, nfeat)


def group_by_split(per_pair: list[dict]) -> dict[str, list[dict]]:
    """``{"overall": all, "i": ..., "v": ..., "other": ...}`` (splits with no pair are left out)."""
    groups = {"overall": per_pair}
    for s in ("i", "v", "other"):
        sel = [p for p in per_pair if p["split"] == s]
        if sel:
            groups[s] = sel
    return groups


def summarize_mma(per_pair: list[dict], thresholds, num_features: list[int]) -> dict:
    """Average per-pair accuracies by split (see :func:`evaluate_hpatches`)."""
    out = {"thresholds": [float(t) for t in thresholds], "mma": {}, "num_matches": {}, "num_pairs": {}}
    for g, sel in group_by_split(per_pair).items():
        out["mma"][g] = np.mean([p["accuracy"] for p in sel], axis=0).tolist() if sel else []
        out["num_matches"][g] = float(np.mean([p["num_matches"] for p in sel])) if sel else 0.0
        out["num_pairs"][g] = len(sel)
    out["num_features"] = float(np.mean(num_features)) if num_features else 0.0
    out["per_pair"] = per_pair
    return out
