"""Training levers, each off by default: the lr schedule (warm-up, cosine decay), an exponential moving
average (EMA) of the weights, a fine-window curriculum, a switch of the network's input normalisation part-way
through a run; and the fine-window hit rate the run logs.

The closed forms (``s`` the optimizer step, from 0; ``W = optim.warmup_steps``, ``T = trainer.max_steps``):

* lr at step ``s`` = ``optim.lr * warmup(s) * decay(s)`` with ``warmup(s) = min(1, (s + 1) / W)`` (1 when
  ``W = 0``) and ``decay(s) = lr_gamma ** (s // lr_step)`` (``schedule = step``) or, for ``schedule = cosine``,
  ``m + (1 - m) (1 + cos(pi min(1, (s - W) / (T - W)))) / 2`` after the warm-up (1 during it; ``m =
  optim.min_lr_frac``), or, for ``schedule = cooldown`` (warm-up, stable, decay), 1 until the run's progress ``p``
  reaches ``1 - c`` and then ``m + (1 - m) (1 - p) / c`` (``c = optim.cooldown_frac``), with ``p = max(s / T, t)``
  and ``t`` the spent share of the time budget (``trainer.max_time``; 0 without one), so that a run the budget stops
  before ``T`` still ends its budget at ``m``.
* EMA after the k-th optimizer step (k = 1, 2, ...): ``e_k = d_k e_{k-1} + (1 - d_k) w_k``, ``e_0 = w_0`` (the
  initial weights), ``d_k = min(optim.ema_decay, (1 + k) / (10 + k))`` (the usual warm-up of the decay, so that a
  short run's average is not dominated by its random initial weights). Floating-point buffers (BatchNorm's running
  statistics) are averaged the same way, integer ones (``num_batches_tracked``) copied.
* window_frac at step ``s`` = ``start + (end - start) * min(1, s / curriculum.steps)`` with ``start =
  curriculum.window_frac_start``, ``end = model.matching.window_frac``.
* input normalisation: ``model.input_norm`` for the optimizer steps ``s < S`` (``S =
  curriculum.input_norm_switch_step``), ``curriculum.input_norm_to`` from step ``S`` on; with a time budget
  (``trainer.max_time = D`` seconds) also from the first step whose training time has reached ``D * S / T``, if that
  comes first, so that a run the budget stops early still spends the same share of it on the second input.
"""

from __future__ import annotations

import math
from typing import Any

import torch

from capslight.geometry import image_to_feature
from capslight.models.backbone import FINE_STRIDE
from capslight.models.matching_layer import window_origin, window_size

__all__ = ["lr_factor", "ema_decay_at", "ema_update", "window_frac_at", "set_window_frac", "curriculum_switch_due",
           "INPUT_NORM_SWITCH_KEY", "IMAGE_SIZE_SWITCH_KEY", "fine_window_hits"]

# The checkpoint key of a run whose input normalisation has switched (curriculum.input_norm_to): {"step", "from",
# "to"}; a resume continues on the second input, and its config check expects model.input_norm to be that one
INPUT_NORM_SWITCH_KEY = "capslight_input_norm_switch"
# The checkpoint key of a run whose training images have switched from curriculum.image_size_start to
# data.image_size: {"step", "from", "to"}; a resume goes on at data.image_size
IMAGE_SIZE_SWITCH_KEY = "capslight_image_size_switch"


def lr_factor(step: int, o: Any, max_steps: int, time_progress: float = 0.0) -> float:
    """The lr multiplier at optimizer step ``step`` (module docstring) for an ``optim`` config ``o``;
    ``time_progress``: the spent share of the time budget (``schedule = cooldown`` only)."""
    w = int(o.warmup_steps)
    warm = min(1.0, (step + 1) / w) if w > 0 else 1.0
    if o.schedule == "step":
        return warm * o.lr_gamma ** (step // o.lr_step)
    if step < w:
        return warm
    m = float(o.min_lr_frac)
    if o.schedule == "cooldown":
        c = float(o.cooldown_frac)
        p = min(1.0, max(step / max(1, max_steps), float(time_progress)))
        return 1.0 if p <= 1.0 - c else m + (1.0 - m) * (1.0 - p) / c
    t = min(1.0, (step - w) / max(1, max_steps - w))
    return m + (1.0 - m) * 0.5 * (1.0 + math.cos(math.pi * t))


def ema_decay_at(k: int, decay: float) -> float:
    """The decay of the ``k``-th EMA update (k >= 1)."""
    return min(float(decay), (1.0 + k) / (10.0 + k))


@torch.no_grad()
def ema_update(ema: torch.nn.Module, net: torch.nn.Module, decay: float) -> None:
    """``ema <- decay * ema + (1 - decay) * net`` over parameters and floating-point buffers; other buffers
    copied. The two modules have the same structure."""
    e_state, n_state = ema.state_dict(keep_vars=True), net.state_dict(keep_vars=True)
    for k, e in e_state.items():
        n = n_state[k].detach()
        if e.is_floating_point():
            e.mul_(decay).add_(n.to(e.dtype), alpha=1.0 - decay)
        else:
            e.copy_(n)


def window_frac_at(step: int, start: float | None, end: float, steps: int) -> float:
    """The fine window fraction of the curriculum at ``step`` (``start`` None: no curriculum, ``end``)."""
    if start is None:
        return float(end)
    return float(start) + (float(end) - float(start)) * min(1.0, step / max(1, steps))


def set_window_frac(net: torch.nn.Module, frac: float) -> None:
    """Make ``net`` (a ``CAPSNet``) search fine windows of ``frac`` of the fine map (the attribute its matcher
    reads at every call; ``CAPSNet.window_frac`` mirrors it)."""
    if not 0 < frac <= 1:
        raise ValueError(f"window_frac={frac} must be in (0, 1]")
    net.matcher.window_frac = float(frac)
    net.window_frac = float(frac)


def curriculum_switch_due(step: int, switch_step: int, max_steps: int, elapsed_s: float | None = None,
                          budget_s: float | None = None) -> bool:
    """Whether the optimizer step ``step`` (from 0) is past a curriculum switch set at ``switch_step`` of
    ``max_steps`` (``curriculum.input_norm_switch_step``, ``curriculum.image_size_switch_step``; module docstring):
    ``step >= switch_step``, or, with a time budget of ``budget_s`` seconds of which ``elapsed_s`` are spent,
    ``elapsed_s >= budget_s * switch_step / max_steps`` (the same share of the budget, when it binds first)."""
    if step >= switch_step:
        return True
    if elapsed_s is None or budget_s is None or max_steps < 1:
        return False
    return elapsed_s >= budget_s * switch_step / max_steps


@torch.no_grad()
def fine_window_hits(out: dict[str, Any], gt1: torch.Tensor, mask: torch.Tensor, matcher: Any) -> torch.Tensor | None:
    """Whether the true match ``gt1 (B, N, 2)`` of each query lies inside the fine window the network searched
    (centred at ``out["center1_f"]``): ``(M,)`` bools for the ``mask (B, N)`` queries; None without a coarse level.

    ``grid`` windows: the ``n x n`` cells from :func:`~capslight.models.matching_layer.window_origin` (each cell
    covering ``stride`` pixels around its centre); ``reference`` windows: ``+-window_frac * side * stride / 2``
    around the centre on each axis (the span of the authors' bilinear samples).
    """
    center = out.get("center1_f")
    if center is None:
        return None
    hw = tuple(out["feats1"]["fine"].shape[-2:])
    s = FINE_STRIDE
    gt = gt1.float()
    if getattr(matcher, "window_mode", "grid") == "reference":
        f = matcher.window_frac
        half = gt.new_tensor([f * hw[1] * s / 2, f * hw[0] * s / 2])
        inside = ((gt - center.float()).abs() <= half).all(-1)
    else:
        n = window_size(hw, matcher.window_frac)
        origin = window_origin(center, n, hw, s).float()
        # cell u covers pixels [s u - 0.5, s u + s - 0.5): in cell units from the map's left/top edge, x maps to
        # (x + 0.5) / s, inside the window when in [origin, origin + n)
        uv = image_to_feature(gt, s) + 0.5
        inside = ((uv >= origin) & (uv < origin + n)).all(-1)
    return inside[mask]
