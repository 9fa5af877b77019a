"""Masks, uncertainty weights and reductions shared by every CAPS loss term.

Every per-query term is reduced the same way: a weighted sum over the valid queries of a pair, with weights
that sum to one per pair (Eq. 5: ``1 / sigma`` normalised, detached; or uniform), then the mean over the pairs of
the batch that have at least one valid query. Invalid queries are excluded with ``torch.where`` *before* any
arithmetic on them, so a NaN/inf in a masked-out prediction contributes neither to the value nor to the gradient.
"""

from __future__ import annotations

import torch

__all__ = ["finite_rows", "sanitize", "uncertainty_weights", "pair_mean", "safe_norm", "masked_mean"]

STD_FLOOR = 1e-3  # pixels; keeps 1 / std finite for a (numerically) one-hot distribution


def finite_rows(*tensors: torch.Tensor) -> torch.Tensor:
    """``(B, N)`` mask: True where every ``(B, N)`` or ``(B, N, k)`` tensor is finite."""
    mask = None
    for t in tensors:
        ok = torch.isfinite(t)
        ok = ok.all(-1) if ok.ndim == 3 else ok
        mask = ok if mask is None else mask & ok
    return mask


def sanitize(t: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """``t`` with the rows outside ``mask (B, N)`` replaced by 0 (gradient 0 there, never NaN)."""
    m = mask if t.ndim == mask.ndim else mask[..., None]
    return torch.where(m, t, torch.zeros((), dtype=t.dtype, device=t.device))


def safe_norm(v: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    """Euclidean norm over the last axis with a finite gradient at 0."""
    return torch.sqrt(v.pow(2).sum(-1) + eps)


def uncertainty_weights(std: torch.Tensor | None, mask: torch.Tensor, reweight: bool = True) -> torch.Tensor:
    """Per-query weights ``(B, N)``: ``1 / std`` (or 1) on ``mask``, 0 elsewhere, normalised to sum 1 per pair.

    Detached (Eq. 5 uses sigma as a weight, not as something to optimise). A pair without valid queries gets
    all-zero weights.
    """
    if reweight:
        if std is None:
            raise ValueError("reweight=True needs the std of the predictions")
        s = sanitize(std.detach().float(), mask).clamp_min(STD_FLOOR)
        w = torch.where(mask, 1.0 / s, torch.zeros_like(s))
    else:
        w = mask.float()
    return w / w.sum(-1, keepdim=True).clamp_min(1e-12)


def pair_mean(values: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Scalar: ``sum_i w_i v_i`` per pair, averaged over pairs whose weights are not all zero.

    ``values`` outside the support of ``weights`` are ignored (even when non-finite). With no valid pair at all
    the result is a zero that is still connected to the graph.
    """
    valid = weights > 0
    per_pair = (sanitize(values, valid) * weights).sum(-1)  # (B,)
    has = valid.any(-1)
    if not has.any():
        return per_pair.sum() * 0.0
    return per_pair[has].mean()


def masked_mean(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Plain mean of ``values[mask]`` (detached diagnostic); NaN-free: 0 when the mask is empty."""
    v = values.detach().float()[mask]
    return v.mean() if v.numel() else v.new_zeros(())
