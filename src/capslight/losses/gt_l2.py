"""Ground-truth supervision ("Ours supervised", Sec. 3.4/4.3): L2 distance of the predicted to the true match.

Reduced like the pose terms (per-pair weighted sum with the ``1/sigma`` or uniform weights, mean over pairs),
over the queries with ``gt_mask`` (and ``has_gt`` for their pair).
"""

from __future__ import annotations

import torch

from capslight.losses.common import (
    STD_FLOOR,
    finite_rows,
    pair_mean,
    safe_norm,
    sanitize,
    uncertainty_weights,
    weighted_mean,
)

__all__ = ["gt_l2_level_term"]


def gt_l2_level_term(xy1: torch.Tensor, std1: torch.Tensor, gt1: torch.Tensor, mask: torch.Tensor,
                     reweight: bool = True, *, weight_norm: str = "pair", std_floor: float = STD_FLOOR,
                     population: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """``(scalar loss, (B, N) detached error in pixels)`` of predictions ``xy1 (B, N, 2)`` vs ``gt1 (B, N, 2)``.

    ``mask (B, N)``: the queries with a valid ground truth that enter this level's loss; ``weight_norm``,
    ``std_floor``, ``population``: the reduction (:func:`~capslight.losses.common.weighted_mean`).
    """
    mask = mask & finite_rows(xy1, std1, gt1)
    dt = torch.promote_types(xy1.dtype, torch.float32)
    err = safe_norm(sanitize(xy1, mask).to(dt) - sanitize(gt1, mask).to(dt))
    if weight_norm == "pair":
        return pair_mean(err, uncertainty_weights(std1, mask, reweight, std_floor)), err.detach()
    return weighted_mean(err, std1, mask, reweight, weight_norm=weight_norm, std_floor=std_floor,
                         population=population), err.detach()
