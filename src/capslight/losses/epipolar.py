"""Camera-pose supervision (Sec. 3.1-3.2): epipolar loss, cycle-consistency loss, uncertainty re-weighting.

Per level (coarse and fine) and per pair (Eq. 5)::

    L = sum_i w_i [ w_epipolar * dist(x1_i, F x0_i) + w_cycle * ||x0_cycle_i - x0_i|| ],
    w_i = (1 / sigma_i) / sum_j (1 / sigma_j)      (uniform with reweight=False)

over the valid queries ``i`` of the pair; the batch value is the mean over pairs. Both the epipolar and the
cycle term are reported separately (each already reduced with the weights ``w_i``).

Toward the authors' implementation (``docs/reference-differences.md``; the caller passes the switches): the cycle
term may have its own mask and its own weights (``1 / (sigma sigma_cycle)``), cycle distances of ``cycle_max_px``
or more count zero, and the weights may be normalised over the whole batch (:func:`~capslight.losses.common.
weighted_mean`).
"""

from __future__ import annotations

import torch

from capslight.geometry import epipolar_lines, point_line_distance
from capslight.losses.common import (
    STD_FLOOR,
    finite_rows,
    pair_mean,
    safe_norm,
    sanitize,
    uncertainty_weights,
    weighted_mean,
)

__all__ = ["epipolar_distance", "cycle_distance", "pose_level_terms", "NORM_GUARDS"]


NORM_GUARDS = ("smooth", "reference")


def epipolar_distance(xy1: torch.Tensor, Fm: torch.Tensor, xy0: torch.Tensor,
                      norm_guard: str = "smooth") -> torch.Tensor:
    """Distance ``(B, N)`` in pixels of ``xy1 (B, N, 2)`` to the epipolar lines ``F xy0`` of ``xy0 (B, N, 2)``.

    Computed in (at least) float32 so that bf16 predictions do not round the distance. ``norm_guard``: see
    :func:`~capslight.geometry.point_line_distance` (``smooth``, or the authors' clamp: ``reference``).
    """
    dt = torch.promote_types(xy1.dtype, torch.float32)
    return point_line_distance(xy1.to(dt), epipolar_lines(Fm.to(dt), xy0.to(dt)), guard=norm_guard)


def cycle_distance(xy0_cycle: torch.Tensor, xy0: torch.Tensor, norm_guard: str = "smooth") -> torch.Tensor:
    """``||xy0_cycle - xy0||`` ``(B, N)`` in pixels: ``sqrt(d^2 + 1e-12)`` (``smooth``) or the plain norm (the
    authors', ``reference``; torch gives it a zero gradient at 0)."""
    dt = torch.promote_types(xy0_cycle.dtype, torch.float32)
    d = xy0_cycle.to(dt) - xy0.to(dt)
    if norm_guard == "reference":
        return torch.linalg.vector_norm(d, dim=-1)
    if norm_guard != "smooth":
        raise ValueError(f"supervision.norm_guard={norm_guard!r} is not one of {'|'.join(NORM_GUARDS)}")
    return safe_norm(d)


def pose_level_terms(xy1: torch.Tensor, std1: torch.Tensor, xy0_cycle: torch.Tensor | None, query0: torch.Tensor,
                     Fm: torch.Tensor, mask: torch.Tensor, reweight: bool = True, *,
                     cycle_mask: torch.Tensor | None = None, cycle_std: torch.Tensor | None = None,
                     cycle_max_px: float | None = None, weight_norm: str = "pair", std_floor: float = STD_FLOOR,
                     population: torch.Tensor | None = None, norm_guard: str = "smooth") -> dict[str, torch.Tensor]:
    """Epipolar and cycle terms of one level.

    Args:
        xy1: ``(B, N, 2)`` predicted matches in image 1; std1: ``(B, N)`` their std.
        xy0_cycle: ``(B, N, 2)`` forward-backward predictions in image 0, or None (no cycle term).
        query0: ``(B, N, 2)``; Fm: ``(B, 3, 3)``; mask: ``(B, N)`` bool, queries that enter this level's loss.
        reweight: ``1 / sigma`` weights (else uniform).
        cycle_mask: ``(B, N)`` the queries of the cycle term (default ``mask``).
        cycle_std: ``(B, N)`` the sigma of the cycle weights (default ``std1``; the authors: ``std1 *
            std0_cycle``).
        cycle_max_px: cycle distances ``>=`` this count 0 (value and gradient; the weights are unchanged), or None.
        weight_norm, std_floor, population: the reduction (:func:`~capslight.losses.common.weighted_mean`).
        norm_guard: ``smooth`` | ``reference``: how the line normal's and the cycle's norms are kept finite
            (:func:`epipolar_distance`, :func:`cycle_distance`).

    Returns:
        ``{"epipolar": scalar, "cycle": scalar (if xy0_cycle), "dist": (B, N) detached epipolar distances,
        "mask": (B, N) the mask actually used (non-finite predictions removed)}``.
    """
    tensors = [xy1, std1] + ([xy0_cycle] if xy0_cycle is not None else [])
    mask = mask & finite_rows(*tensors)
    # capslight's default: one set of per-pair weights shared by both terms
    shared = uncertainty_weights(std1, mask, reweight, std_floor) if (
        weight_norm == "pair" and cycle_mask is None and cycle_std is None) else None

    def reduce(v: torch.Tensor, s: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
        if shared is not None:
            return pair_mean(v, shared)
        return weighted_mean(v, s, m, reweight, weight_norm=weight_norm, std_floor=std_floor, population=population)
    dist = epipolar_distance(sanitize(xy1, mask), Fm, query0, norm_guard)
    out = {"epipolar": reduce(dist, std1, mask), "dist": dist.detach(), "mask": mask}
    if xy0_cycle is not None:
        cmask = mask if cycle_mask is None else cycle_mask & finite_rows(*tensors)
        cstd = std1 if cycle_std is None else cycle_std
        if cycle_std is not None:
            cmask = cmask & finite_rows(cycle_std)
        cyc = cycle_distance(sanitize(xy0_cycle, cmask), query0, norm_guard)
        if cycle_max_px is not None:
            cyc = torch.where(cyc < cycle_max_px, cyc, torch.zeros_like(cyc))
        out["cycle"] = reduce(cyc, cstd, cmask)
    return out
