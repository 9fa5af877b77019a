"""Descriptor matching: mutual nearest neighbours in torch, chunked so that 8k x 8k keypoints fit in memory.

Binary (ORB) descriptors are matched by Hamming distance. The trick: unpack the bits to 0/1 floats, then the
squared Euclidean distance *is* the Hamming distance, so both metrics share one chunked kernel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

__all__ = ["Matches", "PointMatches", "POINT_MATCH_COLUMNS", "mutual_nn_match", "pairwise_sq_distances",
           "unpack_binary"]

# the columns of PointMatches.to_array (a float64 (M, 4) array: the prediction cache's form of point matches)
POINT_MATCH_COLUMNS = ("query", "x1", "y1", "sigma")


@dataclass
class Matches:
    """Index pairs ``(M, 2)`` int64 (row: index into keypoints 0, index into keypoints 1) and their distances ``(M,)``.

    ``distances`` are Euclidean for float descriptors and bit counts for binary ones; ``ratios`` are the
    first-to-second nearest-neighbour distance ratios ``(M,)`` (1 when image 1 has a single descriptor).
    """

    indices: np.ndarray
    distances: np.ndarray
    ratios: np.ndarray

    def __len__(self) -> int:
        return int(self.indices.shape[0])

    def scores(self) -> np.ndarray:
        """A similarity in (0, 1] per match, monotone in the distance (hloc's ``matching_scores0``)."""
        return (1.0 / (1.0 + self.distances)).astype(np.float32)


@dataclass
class PointMatches:
    """Matches of keypoints of image 0 to predicted points of image 1 (not to its keypoints): ``matcher=caps_soft``.

    ``query (M,)`` int64 indices into keypoints 0, ``xy1 (M, 2)`` f32 the predicted locations in image 1 (pixels,
    capslight's origin: the centre of the top-left pixel), ``sigma (M,)`` f32 each prediction's uncertainty
    (pixels of image 1) and ``cycle_error (M,)`` f32 the forward-backward distance in image 0 (pixels; NaN where
    the check was off).
    """

    query: np.ndarray
    xy1: np.ndarray
    sigma: np.ndarray
    cycle_error: np.ndarray

    def __post_init__(self):
        m = len(self.query)
        for name in ("xy1", "sigma", "cycle_error"):
            v = getattr(self, name)
            if len(v) != m or (name == "xy1" and np.asarray(v).shape != (m, 2)):
                raise ValueError(f"PointMatches.{name} has shape {np.asarray(v).shape} for {m} queries")

    def __len__(self) -> int:
        return int(len(self.query))

    def scores(self) -> np.ndarray:
        """A confidence in (0, 1] per match, decreasing in sigma: ``1 / (1 + sigma)``."""
        return (1.0 / (1.0 + self.sigma)).astype(np.float32)

    def to_array(self) -> np.ndarray:
        """``(M, 4)`` float64, columns :data:`POINT_MATCH_COLUMNS` (the cycle error is not kept)."""
        return np.concatenate([np.asarray(self.query, np.float64)[:, None], np.asarray(self.xy1, np.float64),
                               np.asarray(self.sigma, np.float64)[:, None]], 1).reshape(-1, 4)

    @classmethod
    def from_array(cls, a: np.ndarray) -> PointMatches:
        """Inverse of :meth:`to_array` (``cycle_error`` NaN)."""
        a = np.asarray(a)
        if a.ndim != 2 or a.shape[1] != 4 or not np.issubdtype(a.dtype, np.floating):
            raise ValueError(f"point matches must be a float (M, 4) array {POINT_MATCH_COLUMNS}; got {a.dtype} "
                             f"{a.shape}")
        return cls(a[:, 0].astype(np.int64), a[:, 1:3].astype(np.float32), a[:, 3].astype(np.float32),
                   np.full(len(a), np.nan, np.float32))


def unpack_binary(desc: torch.Tensor) -> torch.Tensor:
    """``(N, B)`` uint8 packed bits -> ``(N, 8B)`` float32 of 0/1 (so squared L2 = Hamming)."""
    bits = torch.arange(7, -1, -1, device=desc.device, dtype=torch.uint8)
    return ((desc.unsqueeze(-1) >> bits) & 1).reshape(desc.shape[0], -1).float()


def _as_tensor(x, name: str, device) -> torch.Tensor:
    t = torch.as_tensor(np.ascontiguousarray(x) if isinstance(x, np.ndarray) else x)
    if t.ndim != 2:
        raise ValueError(f"{name} must be (N, D); got shape {tuple(t.shape)}")
    return t.to(device) if device is not None else t


def pairwise_sq_distances(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Squared Euclidean distances ``(N, M)`` between ``a (N, D)`` and ``b (M, D)``, clamped at 0."""
    d = (a * a).sum(-1, keepdim=True) + (b * b).sum(-1)[None] - 2.0 * a @ b.T
    return d.clamp_min_(0.0)


@torch.no_grad()
def mutual_nn_match(
    desc0,
    desc1,
    *,
    metric: str = "auto",
    mutual: bool = True,
    ratio: float | None = None,
    max_distance: float | None = None,
    scores0=None,
    scores1=None,
    min_score: float | None = None,
    chunk_size: int = 2048,
    device: str | torch.device | None = None,
) -> Matches:
    """Nearest-neighbour matching of ``desc0 (N0, D)`` to ``desc1 (N1, D)``.

    Args:
        desc0, desc1: float descriptors (numpy or torch) or packed binary uint8 descriptors (ORB).
        metric: ``"l2"``, ``"hamming"`` or ``"auto"`` (hamming for uint8 input).
        mutual: keep only matches that are each other's nearest neighbour.
        ratio: Lowe's ratio test, keep ``d1 / d2 < ratio`` (None: off).
        max_distance: keep ``d1 <= max_distance`` (None: off).
        scores0, scores1: optional per-keypoint scores ``(N,)``; with ``min_score`` a keypoint scoring below it is
            removed *before* matching (e.g. a detector response or a negated uncertainty).
        chunk_size: rows of ``desc0`` per distance block; the memory peak is ``chunk_size * N1`` floats.
        device: where to compute (default: where ``desc0`` lives).

    Returns:
        :class:`Matches` with indices into the original (unfiltered) keypoint lists.
    """
    if metric not in ("auto", "l2", "hamming"):
        raise ValueError(f"metric={metric!r} is not auto|l2|hamming")
    if ratio is not None and not 0 < ratio <= 1:
        raise ValueError(f"ratio={ratio} must be in (0, 1]")
    if chunk_size <= 0:
        raise ValueError(f"chunk_size={chunk_size} must be > 0")
    d0 = _as_tensor(desc0, "desc0", device)
    d1 = _as_tensor(desc1, "desc1", d0.device)
    if d0.shape[1] != d1.shape[1]:
        raise ValueError(f"descriptor dimensions differ: desc0 {d0.shape[1]}, desc1 {d1.shape[1]}")
    binary = metric == "hamming" or (metric == "auto" and d0.dtype == torch.uint8)
    if binary:
        if d0.dtype != torch.uint8 or d1.dtype != torch.uint8:
            raise ValueError("hamming matching needs packed uint8 descriptors")
        d0, d1 = unpack_binary(d0), unpack_binary(d1)
    else:
        d0, d1 = d0.float(), d1.float()
        if not (torch.isfinite(d0).all() and torch.isfinite(d1).all()):
            raise ValueError("descriptors contain non-finite values")

    idx0 = torch.arange(d0.shape[0], device=d0.device)
    idx1 = torch.arange(d1.shape[0], device=d0.device)
    if min_score is not None:
        for name, s, n in (("scores0", scores0, d0.shape[0]), ("scores1", scores1, d1.shape[0])):
            if s is None or len(s) != n:
                raise ValueError(f"min_score needs {name} with one score per descriptor ({n})")
        keep0 = torch.as_tensor(np.asarray(scores0), device=d0.device) >= min_score
        keep1 = torch.as_tensor(np.asarray(scores1), device=d0.device) >= min_score
        idx0, idx1 = idx0[keep0], idx1[keep1]
        d0, d1 = d0[keep0], d1[keep1]

    empty = Matches(np.zeros((0, 2), np.int64), np.zeros(0, np.float32), np.zeros(0, np.float32))
    n0, n1 = d0.shape[0], d1.shape[0]
    if n0 == 0 or n1 == 0:
        return empty

    nn01 = torch.empty(n0, dtype=torch.long, device=d0.device)
    best01 = torch.empty(n0, device=d0.device)
    second01 = torch.full((n0,), float("inf"), device=d0.device)
    # Column minima accumulated over the row chunks give the 1 -> 0 nearest neighbour for the mutual check.
    best10 = torch.full((n1,), float("inf"), device=d0.device)
    nn10 = torch.zeros(n1, dtype=torch.long, device=d0.device)
    for s in range(0, n0, chunk_size):
        dist = pairwise_sq_distances(d0[s : s + chunk_size], d1)
        k = min(2, n1)
        vals, inds = dist.topk(k, dim=1, largest=False)
        nn01[s : s + chunk_size] = inds[:, 0]
        best01[s : s + chunk_size] = vals[:, 0]
        if k == 2:
            second01[s : s + chunk_size] = vals[:, 1]
        cmin, carg = dist.min(dim=0)
        better = cmin < best10
        best10 = torch.where(better, cmin, best10)
        nn10 = torch.where(better, carg + s, nn10)

    keep = torch.ones(n0, dtype=torch.bool, device=d0.device)
    if mutual:
        keep &= nn10[nn01] == torch.arange(n0, device=d0.device)
    dist1 = best01.sqrt() if not binary else best01.round()
    dist2 = second01.sqrt() if not binary else second01.round()
    ratios = torch.where(torch.isfinite(dist2) & (dist2 > 0), dist1 / dist2.clamp_min(1e-12), torch.ones_like(dist1))
    if ratio is not None:
        keep &= ratios < ratio
    if max_distance is not None:
        keep &= dist1 <= max_distance
    sel = keep.nonzero().squeeze(1)
    indices = torch.stack([idx0[sel], idx1[nn01[sel]]], dim=1)
    return Matches(
        indices.cpu().numpy().astype(np.int64),
        dist1[sel].cpu().numpy().astype(np.float32),
        ratios[sel].cpu().numpy().astype(np.float32),
    )
