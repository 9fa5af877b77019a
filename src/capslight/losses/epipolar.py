"""Camera-pose supervision (Sec. 3.1-3.2): epipolar loss, cycle-consistency loss, uncertainty re-weighting.

Per level (coarse and fine) and per pair (Eq. 5)::

    L = sum_i w_i [ w_epipolar * dist(x1_i, F x0_i) + w_cycle * ||x0_cycle_i - x0_i|| ],
    w_i = (1 / sigma_i) / sum_j (1 / sigma_j)      (uniform with reweight=False)

over the valid queries ``i`` of the pair; the batch value is the mean over pairs. Both the epipolar and the
cycle term are reported separately (each already reduced with the weights ``w_i``).
"""

from __future__ import annotations

import torch

from capslight.geometry import epipolar_lines, point_line_distance
from capslight.losses.common import finite_rows, pair_mean, safe_norm, sanitize, uncertainty_weights

__all__ = ["epipolar_distance", "cycle_distance", "pose_level_terms"]


def epipolar_distance(xy1: torch.Tensor, Fm: torch.Tensor, xy0: torch.Tensor) -> torch.Tensor:
    """Distance ``(B, N)`` in pixels of ``xy1 (B, N, 2)`` to the epipolar lines ``F xy0`` of ``xy0 (B, N, 2)``.

    Computed in (at least) float32 so that bf16 predictions do not round the distance.
    """
    dt = torch.promote_types(xy1.dtype, torch.float32)
    return point_line_distance(xy1.to(dt), epipolar_lines(Fm.to(dt), xy0.to(dt)))


def cycle_distance(xy0_cycle: torch.Tensor, xy0: torch.Tensor) -> torch.Tensor:
    """``||xy0_cycle - xy0||`` ``(B, N)`` in pixels (finite gradient at 0)."""
    dt = torch.promote_types(xy0_cycle.dtype, torch.float32)
    return safe_norm(xy0_cycle.to(dt) - xy0.to(dt))


def pose_level_terms(xy1: torch.Tensor, std1: torch.Tensor, xy0_cycle: torch.Tensor | None, query0: torch.Tensor,
                     Fm: torch.Tensor, mask: torch.Tensor, reweight: bool = True) -> dict[str, torch.Tensor]:
    """Epipolar and cycle terms of one level.

    Args:
        xy1: ``(B, N, 2)`` predicted matches in image 1; std1: ``(B, N)`` their std.
        xy0_cycle: ``(B, N, 2)`` forward-backward predictions in image 0, or None (no cycle term).
        query0: ``(B, N, 2)``; Fm: ``(B, 3, 3)``; mask: ``(B, N)`` bool, queries that enter this level's loss.

    Returns:
        ``{"epipolar": scalar, "cycle": scalar (if xy0_cycle), "dist": (B, N) detached epipolar distances,
        "mask": (B, N) the mask actually used (non-finite predictions removed)}``.
    """
    tensors = [xy1, std1] + ([xy0_cycle] if xy0_cycle is not None else [])
    mask = mask & finite_rows(*tensors)
    w = uncertainty_weights(std1, mask, reweight)
    dist = epipolar_distance(sanitize(xy1, mask), Fm, query0)
    out = {"epipolar": pair_mean(dist, w), "dist": dist.detach(), "mask": mask}
    if xy0_cycle is not None:
        out["cycle"] = pair_mean(cycle_distance(sanitize(xy0_cycle, mask), query0), w)
    return out
