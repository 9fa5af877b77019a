"""CAPS's own matcher at test time (``matcher=caps_soft``): the training-time soft matching with its uncertainty.

For each keypoint of image 0 the network predicts its match in image 1 as in training (Sec. 3.2-3.3): the coarse
distribution over the whole coarse map of image 1, the fine distribution in the window at the coarse peak, the
match = the fine expectation, anywhere in image 1 (not only at its keypoints), and sigma = the square root of
the fine distribution's total variance (the trace of its covariance). Matches are then filtered:

* ``sigma_max``: keep ``sigma <= sigma_max``;
* ``cycle_px``: the forward-backward check: the predicted point is matched back into image 0 by the same
  coarse-to-fine search (from scratch: the coarse search over the whole of image 0, not the training cycle's
  window at the query) and the match is kept when it lands within ``cycle_px`` of the query;
* ``top_k``: then the ``top_k`` lowest sigmas.

``temperature_factor`` scales the softmax temperature of both searches (the matcher's default 0.1; 1 is training's):
a trained network's fine distribution is broad (step 400 of train_long: median sigma 15-18 px at 640 px), and its
expectation leans toward the window's centre, the coarse peak; a sharper one keeps the expectation's sub-cell
interpolation near the fine peak. The matcher's ``snap_px`` (:func:`snap_to_keypoints`) moves each prediction
onto image 1's nearest keypoint instead, as the hloc export has to.

A prediction outside image 1 (the backbone's padding extends the maps past the border) is dropped. All pixel
quantities (``xy1``, ``sigma``, ``sigma_max``, ``cycle_px``) are in pixels of the *given* images, as keypoints are
(with ``resize``, the network's pixels scaled back). Functional core: :func:`select_soft_matches` and
:func:`caps_soft_match`; :class:`CapsSoftMatcher` (in :mod:`capslight.features.matcher_registry`) is the thin matcher.
"""

from __future__ import annotations

import numpy as np

from capslight.features.nearest_neighbours import PointMatches

__all__ = ["select_soft_matches", "caps_soft_match", "check_soft_options", "nearest_points", "best_per_target",
           "snap_to_keypoints"]


def check_soft_options(sigma_max: float | None, top_k: int | None, cycle_px: float | None,
                       prefix: str = "matcher.") -> None:
    """``ValueError`` naming the key for a threshold that is not > 0 (None: off)."""
    for key, v in (("sigma_max", sigma_max), ("top_k", top_k), ("cycle_px", cycle_px)):
        if v is not None and not (np.isfinite(v) and v > 0):
            raise ValueError(f"{prefix}{key}={v} must be > 0 (or null: off)")
    if top_k is not None and int(top_k) != top_k:
        raise ValueError(f"{prefix}top_k={top_k} must be an integer")


def nearest_points(xy: np.ndarray, points: np.ndarray, chunk: int = 4096) -> tuple[np.ndarray, np.ndarray]:
    """For each row of ``xy (N, 2)`` the index ``(N,)`` int64 of the nearest row of ``points (K, 2)`` and its
    distance ``(N,)`` float64 (-1 and inf when ``points`` is empty); ``chunk`` rows of ``xy`` at a time."""
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    points = np.asarray(points, np.float64).reshape(-1, 2)
    idx = np.full(len(xy), -1, np.int64)
    dist = np.full(len(xy), np.inf)
    if len(points) == 0:
        return idx, dist
    for s in range(0, len(xy), chunk):
        d = np.linalg.norm(xy[s : s + chunk, None, :] - points[None], axis=-1)
        idx[s : s + chunk] = d.argmin(1)
        dist[s : s + chunk] = d[np.arange(len(d)), idx[s : s + chunk]]
    return idx, dist


def best_per_target(target: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """Indices ``(M',)`` (ascending) of the rows of ``target (M,)`` (keypoint indices, -1: none) that keep each
    target once: of the rows with one target, the lowest ``sigma (M,)`` (ties: the lower row); -1 rows are dropped."""
    target = np.asarray(target, np.int64).reshape(-1)
    sigma = np.asarray(sigma, np.float64).reshape(-1)
    if target.shape != sigma.shape:
        raise ValueError(f"target {target.shape} and sigma {sigma.shape} differ in length")
    order = np.lexsort((np.arange(len(target)), sigma, target))  # by target, then sigma, then row
    t = target[order]
    first = np.r_[True, t[1:] != t[:-1]] if len(t) else np.zeros(0, bool)
    return np.sort(order[first & (t >= 0)])


def snap_to_keypoints(pm: PointMatches, keypoints1: np.ndarray, snap_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Point matches as keypoint matches: each predicted point of ``pm`` onto the nearest of ``keypoints1 (K, 2)``
    within ``snap_px`` (the others dropped), each keypoint matched once (:func:`best_per_target`). Returns
    ``(indices (M', 2) int64, row (M',) int64)``: keypoint index pairs and the rows of ``pm`` they come from."""
    if not snap_px > 0:
        raise ValueError(f"snap_px={snap_px} must be > 0")
    near, dist = nearest_points(pm.xy1, keypoints1)
    rows = best_per_target(np.where(dist <= snap_px, near, -1), pm.sigma)
    return np.stack([np.asarray(pm.query, np.int64)[rows], near[rows]], 1).reshape(-1, 2), rows


def select_soft_matches(sigma: np.ndarray, *, valid: np.ndarray | None = None, cycle_error: np.ndarray | None = None,
                        sigma_max: float | None = None, top_k: int | None = None,
                        cycle_px: float | None = None) -> np.ndarray:
    """Indices ``(M,)`` (ascending) of the predictions ``sigma (N,)`` that pass the filters.

    ``valid (N,)`` bool: candidates at all (default: all); ``sigma <= sigma_max``; ``cycle_error (N,) <= cycle_px``
    (NaN fails; ``cycle_error`` is needed when ``cycle_px`` is set); then of those the ``top_k`` smallest sigmas
    (ties: the lower index). None: that filter off.
    """
    check_soft_options(sigma_max, top_k, cycle_px, prefix="")
    sigma = np.asarray(sigma, np.float64).reshape(-1)
    keep = np.isfinite(sigma) if valid is None else np.asarray(valid, bool) & np.isfinite(sigma)
    if keep.shape != sigma.shape:
        raise ValueError(f"valid has shape {keep.shape} for {len(sigma)} predictions")
    if sigma_max is not None:
        keep &= sigma <= sigma_max
    if cycle_px is not None:
        if cycle_error is None:
            raise ValueError("cycle_px is set but no cycle_error was given")
        err = np.asarray(cycle_error, np.float64).reshape(-1)
        if err.shape != sigma.shape:
            raise ValueError(f"cycle_error has shape {err.shape} for {len(sigma)} predictions")
        keep &= np.nan_to_num(err, nan=np.inf) <= cycle_px
    idx = np.flatnonzero(keep)
    if top_k is not None and len(idx) > top_k:
        order = np.argsort(sigma[idx], kind="stable")[: int(top_k)]
        idx = np.sort(idx[order])
    return idx


def caps_soft_match(caps, maps0, maps1, keypoints0: np.ndarray, *, sigma_max: float | None = None,
                    top_k: int | None = None, cycle_px: float | None = None, chunk: int = 1024,
                    temperature_factor: float = 1.0) -> PointMatches:
    """Soft matches of ``keypoints0 (N, 2)`` (pixels of image 0) in image 1 (module docstring), both directions at
    the network's temperature times ``temperature_factor``.

    ``caps``: a :class:`~capslight.features.caps.CAPS`; ``maps0`` / ``maps1``: its
    :meth:`~capslight.features.caps.CAPS.dense_maps` of the two images. The backward search runs only for the
    predictions that pass the inside and ``sigma_max`` filters, from each prediction clamped into image 1.
    """
    check_soft_options(sigma_max, top_k, cycle_px)
    kp0 = np.asarray(keypoints0, np.float32).reshape(-1, 2)
    fwd = caps.soft_match(maps0, maps1, kp0, chunk=chunk, temperature_factor=temperature_factor)
    cycle = np.full(len(kp0), np.nan, np.float32)
    if cycle_px is not None:
        cand = select_soft_matches(fwd["sigma"], valid=fwd["inside"], sigma_max=sigma_max)
        if len(cand):
            h, w = maps1.image_hw
            start = np.clip(fwd["xy1"][cand], -0.5, [w - 0.5, h - 0.5]).astype(np.float32)
            bwd = caps.soft_match(maps1, maps0, start, chunk=chunk, temperature_factor=temperature_factor)
            cycle[cand] = np.linalg.norm(bwd["xy1"] - kp0[cand], axis=1)
    idx = select_soft_matches(fwd["sigma"], valid=fwd["inside"], cycle_error=cycle if cycle_px is not None else None,
                              sigma_max=sigma_max, top_k=top_k, cycle_px=cycle_px)
    return PointMatches(idx.astype(np.int64), fwd["xy1"][idx], fwd["sigma"][idx], cycle[idx])
