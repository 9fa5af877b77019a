"""Masks, uncertainty weights and reductions shared by every CAPS loss term.

Every per-query term is reduced by :func:`weighted_mean`, one of two ways (``supervision.weight_norm``):

* ``pair`` (capslight's default): a weighted sum over the valid queries of a pair, with weights that sum to one
  per pair (Eq. 5: ``1 / sigma`` normalised, detached; or uniform), then the mean over the pairs of the batch
  that have at least one valid query (:func:`uncertainty_weights`, :func:`pair_mean`);
* ``batch`` (the authors' implementation): the ``1 / sigma`` weights are normalised over the whole batch, so a
  pair with sharp predictions weighs more than one with broad predictions (:func:`batch_mean`).

Invalid queries are excluded with ``torch.where`` *before* any arithmetic on them, so a NaN/inf in a masked-out
prediction contributes neither to the value nor to the gradient.
"""

from __future__ import annotations

import torch

__all__ = ["finite_rows", "sanitize", "uncertainty_weights", "pair_mean", "batch_mean", "weighted_mean",
           "safe_norm", "masked_mean", "STD_FLOOR", "WEIGHT_NORMS"]

STD_FLOOR = 1e-3  # default supervision.std_floor: keeps 1 / std finite for a (numerically) one-hot distribution
WEIGHT_NORMS = ("pair", "batch")
BATCH_NORM_EPS = 1e-8  # the authors' guard in the batch normalisation (weights / (mean + eps)), kept for fidelity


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


def uncertainty_weights(std: torch.Tensor | None, mask: torch.Tensor, reweight: bool = True,
                        std_floor: float = STD_FLOOR) -> torch.Tensor:
    """Per-query weights ``(B, N)``: ``1 / max(std, std_floor)`` (or 1) on ``mask``, 0 elsewhere, normalised to sum
    1 per pair.

    Detached (Eq. 5 uses sigma as a weight, not as something to optimise). A pair without valid queries gets
    all-zero weights.
    """
    if reweight:
        if std is None:
            raise ValueError("reweight=True needs the std of the predictions")
        s = sanitize(std.detach().float(), mask).clamp_min(std_floor)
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


def batch_mean(values: torch.Tensor, std: torch.Tensor | None, mask: torch.Tensor, population: torch.Tensor,
               reweight: bool = True, std_floor: float = STD_FLOOR) -> torch.Tensor:
    """Scalar: the authors' batch-normalised weighted mean of ``values (B, N)`` over ``mask (B, N)``.

    With ``P`` the queries of ``population (B, N)`` (every valid query of the batch, ``mask`` a subset) and ``n =
    |P|``: ``u_i = 1 / max(std_i, std_floor)`` (1 without ``reweight``), ``w_i = u_i / mean_P(u)`` on ``mask`` and 0
    elsewhere, ``w_i <- w_i / (mean_P(w) + 1e-8)`` and the result ``mean_P(w v) = sum_mask w_i v_i / n``. So every
    query of the batch shares one normalisation (a pair's weight grows with its number of confident queries).
    The weights are detached; in the precision of ``values`` (at least float32). An empty population gives a zero
    still connected to the graph.
    """
    dt = torch.promote_types(values.dtype, torch.float32)
    mask = mask & population
    n = population.sum()
    if n == 0:
        return values.sum() * 0.0
    if reweight:
        if std is None:
            raise ValueError("reweight=True needs the std of the predictions")
        s = sanitize(std.detach().to(dt), population).clamp_min(std_floor)
        u = torch.where(population, 1.0 / s, torch.zeros_like(s))
        w = u / (u.sum() / n)
    else:
        w = population.to(dt)
    w = torch.where(mask, w, torch.zeros_like(w))
    w = w / (w.sum() / n + BATCH_NORM_EPS)
    return (sanitize(values.to(dt), mask) * w).sum() / n


def weighted_mean(values: torch.Tensor, std: torch.Tensor | None, mask: torch.Tensor, reweight: bool = True, *,
                  weight_norm: str = "pair", std_floor: float = STD_FLOOR,
                  population: torch.Tensor | None = None) -> torch.Tensor:
    """Scalar: ``values (B, N)`` reduced over ``mask`` with the ``1 / sigma`` weights of ``std (B, N)`` (uniform
    without ``reweight``), normalised per ``pair`` (:func:`pair_mean`) or over the ``batch`` (:func:`batch_mean`,
    over ``population``, default ``mask``)."""
    if weight_norm == "pair":
        return pair_mean(values, uncertainty_weights(std, mask, reweight, std_floor))
    if weight_norm != "batch":
        raise ValueError(f"supervision.weight_norm={weight_norm!r} is not one of {WEIGHT_NORMS}")
    pop = mask if population is None else population
    if reweight and std is not None:
        pop = pop & finite_rows(std)
    return batch_mean(values, std, mask, pop, reweight, std_floor)


def masked_mean(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Plain mean of ``values[mask]`` (detached diagnostic); NaN-free: 0 when the mask is empty."""
    v = values.detach().float()[mask]
    return v.mean() if v.numel() else v.new_zeros(())
