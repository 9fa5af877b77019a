"""``PosePairDataset``: pairs from shards -> the training batch items of ``docs/contracts.md``.

Every random choice of a sample (query points, colour jitter) comes from a generator seeded by
``(seed, epoch, index)``: the train sampler yields keys ``k = epoch * len + index``
(``capslight.data.sampler.EpochSeededSampler``; a plain index is epoch 0), so a sample does not depend on
which worker made it or in what order, and the same seed gives the same batches with any number of workers.

Bad samples (an undecodable image, a missing key, and whatever else ``capslight-data check`` refuses, by the same
functions: a non-finite or non-rigid pose, a self pair or one without baseline, NaN keypoints, a depth map without a
positive finite value) are replaced by another deterministic sample and counted in shared memory (visible in the
main process whatever the worker count); more than ``max_bad_fraction`` of them stops the run with an error naming
the shards.
"""

from __future__ import annotations

import glob
import multiprocessing as mp
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from capslight.data.shards import (
    ShardError,
    ShardReader,
    validate_depth,
    validate_intrinsics,
    validate_pair,
    validate_pose,
)
from capslight.data.transforms import color_jitter, normalize_np, resize_crop, transform_points
from capslight.geometry import epipolar_lines, fundamental_from_pose, relative_pose, warp_depth
from capslight.keypoints.sift import detect_sift

__all__ = [
    "resolve_shards",
    "PosePairDataset",
    "BadDataError",
    "lines_cross_image",
    "gt_from_depth",
    "sample_queries",
    "reference_query_mask",
    "QUERY_PRUNING",
    "REFERENCE_DEPTH_RANGE",
]

QUERY_PRUNING = ("exact", "reference")
# The depth range of the reference's pruning (MegaDepth's reconstruction units).
REFERENCE_DEPTH_RANGE = (4.0, 400.0)

_MAX_REPLACEMENTS = 16


class BadDataError(RuntimeError):
    """Too many bad samples; ``shards`` names the shards they came from, ``pair`` (``"<shard>:<pair>"``) and
    ``key`` the last bad sample and the shard key that was wrong; the error it raised is chained as the cause."""

    def __init__(self, msg: str, shards: Sequence[str], key: str | None = None, pair: str | None = None):
        self.shards = list(shards)
        self.key = key
        self.pair = pair
        super().__init__(msg)


def resolve_shards(spec: str | Path | Sequence[str | Path]) -> list[Path]:
    """A glob, a folder (``*.h5`` inside), a file, or a list of those -> shard paths (sorted within each entry,
    the entries in their order).

    ValueError when nothing matches, and in a list when one entry matches nothing (a pooled training set must not
    lose a part silently because it was not built), naming the entry. A shard matched by two entries counts once.
    """
    specs = [spec] if isinstance(spec, str | Path) else list(spec)
    out: list[Path] = []
    seen: set[Path] = set()
    for s in specs:
        p = Path(s)
        if p.is_dir():
            found = sorted(p.glob("*.h5"))
        elif any(ch in str(s) for ch in "*?["):
            found = sorted(Path(m) for m in glob.glob(str(s)))
        elif p.is_file():
            found = [p]
        else:
            raise ValueError(f"no shard at {s}")
        found = [f for f in found if not f.name.endswith(".tmp")]
        if not found:
            raise ValueError(f"no shards match {s}" + (f" (one of {[str(x) for x in specs]})" if len(specs) > 1 else ""))
        for f in found:
            if f.resolve() not in seen:
                seen.add(f.resolve())
                out.append(f)
    return out


def lines_cross_image(lines: torch.Tensor, size_hw: tuple[int, int]) -> torch.Tensor:
    """``(..., 3)`` lines -> ``(...)`` bool: the line passes through the image ``[-0.5, W-0.5] x [-0.5, H-0.5]``.

    A line crosses a convex rectangle iff its four corners are not all strictly on one side. A degenerate line
    (``a = b = 0``) crosses nothing.
    """
    h, w = size_hw
    corners = lines.new_tensor([[-0.5, -0.5, 1], [w - 0.5, -0.5, 1], [-0.5, h - 0.5, 1], [w - 0.5, h - 0.5, 1]])
    side = lines @ corners.T  # (..., 4)
    crosses = (side.amax(-1) >= 0) & (side.amin(-1) <= 0)
    return crosses & (lines[..., :2].norm(dim=-1) > 1e-12 * lines.norm(dim=-1).clamp_min(1e-30))


def gt_from_depth(
    xy0: np.ndarray,
    depth0: np.ndarray,
    depth1: np.ndarray,
    K0: np.ndarray,
    K1: np.ndarray,
    T_0to1: np.ndarray,
    rel_tol: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """Ground-truth matches ``(M, 2)`` in image 1 (0 where not valid) and validity ``(M,)`` of ``xy0 (M, 2)``.

    :func:`capslight.geometry.warp_depth` with the training settings: bilinear depth (only where the four
    neighbours agree to ``rel_tol``), occlusion when depth1 disagrees with the warped depth by more than
    ``rel_tol * z1`` (``data.depth_rel_tol``, 0.05 by default).
    """
    x1, valid = warp_depth(xy0, depth0, K0, K1, T_0to1, depth1, rel_tol=rel_tol, interpolation="bilinear",
                           tol_relative_to="warped")
    return np.where(valid[:, None], x1, 0.0).astype(np.float32), valid


def reference_query_mask(
    xy0: np.ndarray,
    F: np.ndarray,
    size_hw: tuple[int, int],
    K0: np.ndarray,
    K1: np.ndarray,
    T_0to1: np.ndarray,
    depth_range: tuple[float, float] = REFERENCE_DEPTH_RANGE,
) -> np.ndarray:
    """The authors' query pruning (``data.query_pruning=reference``): bool ``(N,)`` keep-mask of ``xy0 (N, 2)``.

    Two loose tests, as in the CAPS reference implementation:

    * corner/diagonal: with the epipolar line ``F x0`` scaled to unit normal, the point is dropped when *any* of
      image 1's corner pixels ``(0, 0), (0, H-1), (W-1, 0), (W-1, H-1)`` is farther from it than the diagonal
      ``sqrt(W^2 + H^2)``; a line that misses the image by less than about the diagonal is kept;
    * depth range: the point lifted to depths ``d_min`` and ``d_max`` of camera 0 and moved into image 1 is
      dropped when both positions lie beyond the same border (``x < 0``, ``y < 0``, ``x > W-1`` or ``y > H-1``).
      As the reference does, the projections are divided by the camera-0 depth ``d`` (not by the depth in camera
      1), so this test is exact only where the depth does not change between the views.

    ``size_hw`` is image 1's ``(H, W)``. :func:`lines_cross_image` is the exact test (``data.query_pruning=exact``).
    """
    h, w = size_hw
    xy0 = np.asarray(xy0, np.float64)
    hom = np.concatenate([xy0, np.ones((len(xy0), 1))], 1)
    lines = hom @ np.asarray(F, np.float64).T
    lines = lines / np.clip(np.linalg.norm(lines[:, :2], axis=1, keepdims=True), 1e-10, None)
    corners = np.array([[0, 0, 1], [0, h - 1, 1], [w - 1, 0, 1], [w - 1, h - 1, 1]], np.float64)
    far = (np.abs(lines @ corners.T) > np.sqrt(w**2 + h**2)).any(1)
    R, t = np.asarray(T_0to1, np.float64)[:3, :3], np.asarray(T_0to1, np.float64)[:3, 3]
    rays = hom @ np.linalg.inv(np.asarray(K0, np.float64)).T
    beyond = []
    for d in depth_range:
        p = (d * rays @ R.T + t) @ np.asarray(K1, np.float64).T
        q = p[:, :2] / (d + 1e-10)
        beyond.append(np.stack([q[:, 0] < 0, q[:, 1] < 0, q[:, 0] > w - 1, q[:, 1] > h - 1], 1))
    out_of_range = (beyond[0] & beyond[1]).any(1)
    return ~(far | out_of_range)


def sample_queries(
    rng: np.random.Generator,
    keypoints: np.ndarray,
    F: torch.Tensor,
    size_hw: tuple[int, int],
    num_queries: int,
    sift_fraction: float,
    pruning: str = "exact",
    cameras: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``num_queries`` query points ``(N, 2)`` of image 0 and their mask ``(N,)``.

    ``round(sift_fraction * N)`` come from ``keypoints`` (inside image 0), the rest are uniform random; candidates
    that cannot have a match in image 1 are pruned (the paper's pruning): ``pruning="exact"``: their epipolar line
    misses image 1 (:func:`lines_cross_image`); ``"reference"``: the authors' loose test
    (:func:`reference_query_mask`, needs ``cameras = (K0, K1, T_0to1)``). A shortfall of SIFT points is filled
    with random ones; if still short, pruned candidates pad the array with ``mask = False``.
    """
    if pruning not in QUERY_PRUNING:
        raise ValueError(f"query pruning must be one of {QUERY_PRUNING}; got {pruning!r}")
    if pruning == "reference" and cameras is None:
        raise ValueError("query pruning 'reference' needs cameras=(K0, K1, T_0to1)")
    h, w = size_hw
    kp = keypoints[(keypoints[:, 0] >= 0) & (keypoints[:, 0] <= w - 1) & (keypoints[:, 1] >= 0)
                   & (keypoints[:, 1] <= h - 1)] if len(keypoints) else np.zeros((0, 2), np.float32)
    kp = kp[rng.permutation(len(kp))]
    rnd = rng.uniform([0, 0], [w - 1, h - 1], (2 * num_queries, 2)).astype(np.float32)
    cand = np.concatenate([kp, rnd]).astype(np.float32)
    is_sift = np.arange(len(cand)) < len(kp)
    if pruning == "exact":
        lines = epipolar_lines(F[None].double(), torch.from_numpy(cand)[None].double())[0]
        ok = lines_cross_image(lines, size_hw).numpy()
    else:
        ok = reference_query_mask(cand, F.double().numpy(), size_hw, *cameras)
    n_sift = min(int(round(sift_fraction * num_queries)), int((ok & is_sift).sum()))
    chosen = list(np.flatnonzero(ok & is_sift)[:n_sift])
    chosen += list(np.flatnonzero(ok & ~is_sift)[: num_queries - len(chosen)])
    n_valid = len(chosen)
    if n_valid < num_queries:
        chosen += list(np.flatnonzero(~ok)[: num_queries - n_valid])
    q = np.zeros((num_queries, 2), np.float32)
    mask = np.zeros(num_queries, bool)
    q[: len(chosen)] = cand[chosen]
    mask[:n_valid] = True
    return q, mask


class PosePairDataset(Dataset):
    """Pose pairs from shards; ``ds[epoch * len(ds) + i]`` (or ``ds[(epoch, i)]``) is one batch-contract item.

    Args:
        shards: glob / folder / file / list of them.
        image_size: ``(H, W)`` of the output images.
        num_queries: N (fixed; padding is masked out).
        sift_fraction: fraction of queries at stored SIFT keypoints.
        augment: colour jitter (``jitter`` = dict or ColorJitterConfig with brightness/contrast/saturation/hue/p).
        max_rotation_deg: drop pairs with a larger stored relative rotation.
        max_pairs: keep this many pairs, evenly spaced (deterministic validation subsets).
        depth_rel_tol: depth-consistency tolerance of the ground truth.
        query_pruning: ``"exact"`` (epipolar line crosses image 1) or ``"reference"`` (the authors' loose
            corner/diagonal + depth-range test), see :func:`sample_queries`.
        max_bad_fraction: more bad samples than this fraction raises :class:`BadDataError`.
    """

    def __init__(
        self,
        shards: str | Path | Sequence[str | Path],
        image_size: Sequence[int] = (240, 320),
        num_queries: int = 500,
        sift_fraction: float = 0.9,
        augment: bool = False,
        jitter: Any = None,
        seed: int = 0,
        max_rotation_deg: float | None = None,
        max_pairs: int | None = None,
        depth_rel_tol: float = 0.05,
        max_bad_fraction: float = 0.01,
        num_sift: int = 1024,
        query_pruning: str = "reference",
    ):
        if query_pruning not in QUERY_PRUNING:
            raise ValueError(f"data.query_pruning={query_pruning!r} must be one of {QUERY_PRUNING}")
        self.query_pruning = query_pruning
        self.shard_paths = resolve_shards(shards)
        self.readers = [ShardReader(p) for p in self.shard_paths]
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.num_queries = int(num_queries)
        self.sift_fraction = float(sift_fraction)
        self.augment = bool(augment)
        self.jitter = _jitter_dict(jitter)
        self.seed = int(seed)
        self.depth_rel_tol = float(depth_rel_tol)
        self.max_bad_fraction = float(max_bad_fraction)
        self.num_sift = int(num_sift)
        index = []
        for s, r in enumerate(self.readers):
            rot = r.pairs_table()["rotation_deg"]
            r.close()  # reopened lazily where used: no HDF5 handle is inherited by a forked worker
            keep = np.arange(len(r)) if max_rotation_deg is None else np.flatnonzero(rot <= max_rotation_deg)
            index.append(np.stack([np.full(len(keep), s), keep], 1))
        idx = np.concatenate(index).astype(np.int64) if index else np.zeros((0, 2), np.int64)
        if max_pairs is not None and len(idx) > max_pairs:
            idx = idx[np.linspace(0, len(idx) - 1, int(max_pairs)).round().astype(np.int64)]
        if len(idx) == 0:
            raise ValueError(f"no pairs in {[str(p) for p in self.shard_paths]} (after max_rotation_deg)")
        self.index = idx  # (P, 2) shard, pair: O(pairs) integers, no images are preloaded
        # Shared counters: inherited by DataLoader workers (fork or spawn), read in the main process.
        self._bad = mp.Array("l", len(self.readers))
        self._seen = mp.Value("l", 0)

    def fingerprint(self) -> str:
        """One hash of the content of this set's shards, in the order their pairs are indexed (each shard's
        :meth:`ShardReader.fingerprint`; the folder the shards lie in is not part of it, so moved data keeps it)."""
        import hashlib
        import json

        return hashlib.sha256(json.dumps([r.fingerprint() for r in self.readers]).encode()).hexdigest()

    # -- bad-sample accounting ------------------------------------------------------------------------------------
    @property
    def bad_samples(self) -> int:
        return int(sum(self._bad[:]))

    @property
    def samples_seen(self) -> int:
        return int(self._seen.value)

    @property
    def bad_shards(self) -> dict[str, int]:
        """``{shard file name: bad samples}`` for shards with at least one."""
        return {self.shard_paths[i].name: int(c) for i, c in enumerate(self._bad[:]) if c}

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, key: int | tuple[int, int] | tuple[int, int, int, int]) -> dict[str, Any]:
        size: tuple[int, int] | None = None
        if isinstance(key, int | np.integer):
            epoch, i = divmod(int(key), len(self))  # k = epoch * n + i (EpochSeededSampler)
        elif len(key) in (2, 4):
            epoch, i = int(key[0]), int(key[1])
            if len(key) == 4:  # (epoch, i, H, W): this sample at (H, W) (EpochSeededSampler.image_size)
                size = (int(key[2]), int(key[3]))
                if min(size) < 1:
                    raise ValueError(f"PosePairDataset: image size {size} in key {key} must be positive")
        else:
            raise TypeError(f"PosePairDataset key {key!r}: an int, (epoch, i) or (epoch, i, H, W)")
        with self._seen.get_lock():
            self._seen.value += 1
        last: Exception | None = None
        where = ""
        for attempt in range(_MAX_REPLACEMENTS):
            # The replacement of a bad sample is itself deterministic in (index, attempt).
            j = i if attempt == 0 else int(np.random.default_rng([self.seed, i, attempt]).integers(len(self)))
            try:
                return self.load(j, epoch, size)
            except (ShardError, ValueError) as e:
                last = e
                s, p = (int(v) for v in self.index[j])
                where = f"{self.shard_paths[s].name}:{p}"
                with self._bad.get_lock():
                    self._bad[s] += 1
                self._check_bad(e, where)
        raise BadDataError(f"{_MAX_REPLACEMENTS} bad samples in a row around index {i}; last: pair {where}: {last}",
                           list(self.bad_shards), key=getattr(last, "key", None), pair=where) from last

    def _check_bad(self, last: Exception, where: str) -> None:
        bad = self.bad_samples
        if bad > self.max_bad_fraction * max(self.samples_seen, len(self)):
            shards = self.bad_shards
            raise BadDataError(
                f"{bad} bad samples (more than data.max_bad_fraction={self.max_bad_fraction} of "
                f"{max(self.samples_seen, len(self))}); bad shards: {shards}; last: pair {where}: {last}",
                list(shards), key=getattr(last, "key", None), pair=where) from last

    # -- one sample -------------------------------------------------------------------------------------------------
    def load(self, j: int, epoch: int = 0, size: tuple[int, int] | None = None) -> dict[str, Any]:
        """Item ``j`` of the (filtered) pair list at ``size`` ``(H, W)`` (None: :attr:`image_size`); raises
        ``ShardError``/``ValueError`` for bad data."""
        s, p = (int(v) for v in self.index[j])
        r = self.readers[s]
        rng = np.random.default_rng([self.seed, epoch, j])
        pair = r.pair(p)
        H, W = size if size is not None else self.image_size
        # The rules of ``capslight-data check`` (capslight.data.check.check_shard), applied to this pair's data.
        bad_p = validate_pair(pair["image0"], pair["image1"], r.num_images)
        if bad_p:
            raise ShardError(r.path, f"pairs[{p}]", bad_p)
        views = []
        for v in ("image0", "image1"):
            k = pair[v]
            cam = r.camera(k)
            bad_k = validate_intrinsics(cam["K"], cam["width"], cam["height"])
            if bad_k:
                raise ShardError(r.path, f"images/K[{k}]", f"pair {p}: {bad_k}")
            bad_t = validate_pose(cam["T_w2c"])
            if bad_t:
                raise ShardError(r.path, f"images/T_w2c[{k}]", f"pair {p}: {bad_t}")
            img = r.image(k)
            if img.shape[:2] != (cam["height"], cam["width"]):
                raise ShardError(r.path, f"encoded/{k:06d}", f"pair {p}: decoded size {img.shape[1]}x"
                                 f"{img.shape[0]} != stored {cam['width']}x{cam['height']}")
            depth = r.depth(k)
            if depth is not None:
                bad_d = validate_depth(depth, cam["height"], cam["width"])
                if bad_d:
                    raise ShardError(r.path, f"depth/{k:06d}", f"pair {p}: {bad_d}")
            kp = r.keypoints(k) if v == "image0" else None
            if v == "image0" and kp is None and self.sift_fraction > 0:
                kp = detect_sift(img, self.num_sift)  # shards without stored candidates (slow path)
            img2, K2, d2, params = resize_crop(img, cam["K"], (H, W), depth)
            if kp is not None:
                kp = transform_points(kp, params)
            views.append((img2, K2, d2, kp, cam["T_w2c"]))
        (im0, K0, d0, kp0, T0), (im1, K1, d1, _, T1) = views
        bad_p = validate_pair(pair["image0"], pair["image1"], r.num_images, T0, T1)
        if bad_p:
            raise ShardError(r.path, f"pairs[{p}]", bad_p)
        T_0to1 = relative_pose(T0, T1)
        if not np.isfinite(T_0to1).all():
            raise ShardError(r.path, f"images/T_w2c[{pair['image0']}]", "singular pose")
        Ft = fundamental_from_pose(torch.from_numpy(K0)[None], torch.from_numpy(K1)[None],
                                   torch.from_numpy(T_0to1)[None])[0]
        q, qmask = sample_queries(rng, kp0 if kp0 is not None else np.zeros((0, 2), np.float32), Ft, (H, W),
                                  self.num_queries, self.sift_fraction, self.query_pruning, (K0, K1, T_0to1))
        has_gt = d0 is not None and d1 is not None
        if has_gt:
            gt1, gmask = gt_from_depth(q, d0, d1, K0, K1, T_0to1, self.depth_rel_tol)
            gmask &= qmask
            gt1[~gmask] = 0
        else:
            gt1, gmask = np.zeros_like(q), np.zeros(len(q), bool)
        t0, t1 = im0.astype(np.float32) / 255.0, im1.astype(np.float32) / 255.0
        if self.augment:
            jit = self.jitter
            params = {k: jit[k] for k in ("brightness", "contrast", "saturation", "hue")}
            if rng.random() < jit["p"]:
                t0 = color_jitter(t0, rng, **params)
            if rng.random() < jit["p"]:
                t1 = color_jitter(t1, rng, **params)
        return {
            "image0": normalize_np(t0),
            "image1": normalize_np(t1),
            "K0": torch.from_numpy(K0).float(),
            "K1": torch.from_numpy(K1).float(),
            "T_0to1": torch.from_numpy(T_0to1).float(),
            "F": Ft.float(),
            "query0": torch.from_numpy(q),
            "query_mask": torch.from_numpy(qmask),
            "gt1": torch.from_numpy(gt1),
            "gt_mask": torch.from_numpy(gmask),
            "has_gt": torch.tensor(has_gt),
            "scene": pair["scene"],
            "pair_id": f"{r.path.name}:{p}",
        }


def _jitter_dict(jitter: Any) -> dict[str, float]:
    d = {"brightness": 1.0, "contrast": 1.0, "saturation": 1.0, "hue": 0.4, "p": 1.0}
    if jitter is None:
        return d
    for k in d:
        if isinstance(jitter, dict):
            if k in jitter:
                d[k] = float(jitter[k])
        elif hasattr(jitter, k):
            d[k] = float(getattr(jitter, k))
    return d
