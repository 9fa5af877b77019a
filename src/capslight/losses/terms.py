"""The registry of loss terms: each supervision is a weighted sum of these (``supervision.terms``).

==========  ====================================================  =========
term        per level ``l`` (coarse, fine)                        needs GT
==========  ====================================================  =========
epipolar    distance of the prediction to the epipolar line        no
cycle       forward-backward (cycle-consistency) distance          no
gt_l2       L2 distance to the ground-truth match ``gt1``          yes
triplet     UCN-style hardest-negative triplet loss                yes
==========  ====================================================  =========

A term is a function ``(ctx, level) -> scalar`` of a :class:`LossContext` (one per forward pass: the batch, the
outputs, the masks and what several terms share, computed once). Register a new one with :func:`register_term`;
its name becomes a valid key of ``supervision.terms`` once it is also a field of
:class:`capslight.config.TermsConfig` (a test checks that the two agree, so a misspelt term still fails at compose
time).

Fine-level masks. A term that declares ``fine_mask="pose"`` or ``"gt"`` drops, at the fine level, the queries whose
fine window was placed (``center1_f``) farther than ``coarse_mask_px`` from the epipolar line (``pose``) or from
``gt1`` (``gt``): such a window can hardly contain the match, so the fine loss of that query would teach noise.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import torch

from capslight.losses.common import finite_rows, safe_norm, sanitize
from capslight.losses.epipolar import epipolar_distance, pose_level_terms
from capslight.losses.gt_l2 import gt_l2_level_term
from capslight.losses.triplet import triplet_level_term
from capslight.models.backbone import COARSE_STRIDE, FINE_STRIDE

__all__ = ["LossTerm", "LossContext", "TERMS", "register_term", "LEVEL_SUFFIX"]

LEVEL_SUFFIX = {"coarse": "c", "fine": "f"}
_STRIDES = {"coarse": COARSE_STRIDE, "fine": FINE_STRIDE}


@dataclass(frozen=True)
class LossTerm:
    """One registered term: ``fn(ctx, level) -> scalar``; ``needs_gt``: reads ``batch["gt1"]``/``["gt_mask"]``;
    ``fine_mask``: ``"pose"`` | ``"gt"`` | None, the coarse mask its fine level uses (reported as
    ``mask_fraction``)."""

    name: str
    fn: Callable[[LossContext, str], torch.Tensor]
    needs_gt: bool = False
    fine_mask: str | None = None


TERMS: dict[str, LossTerm] = {}


def register_term(name: str, *, needs_gt: bool = False, fine_mask: str | None = None):
    """Decorator: register ``fn(ctx, level) -> scalar`` as the loss term ``name``."""

    def deco(fn: Callable[[LossContext, str], torch.Tensor]):
        if name in TERMS:
            raise ValueError(f"loss term {name!r} is registered twice")
        TERMS[name] = LossTerm(name, fn, needs_gt, fine_mask)
        return fn

    return deco


class LossContext:
    """What the terms of one forward pass share; each piece is computed once, on first use.

    Args:
        outputs, batch: the network's outputs and the batch (``docs/contracts.md``).
        reweight: 1/sigma weights (Eq. 5) instead of uniform ones.
        coarse_mask_px: the fine-level coarse mask radius in pixels, or None (off).
        triplet_args: ``margin``, ``neg_radius_px``, ``num_neg`` of the triplet term.
    """

    def __init__(self, outputs: dict[str, Any], batch: dict[str, Any], reweight: bool,
                 coarse_mask_px: float | None, triplet_args: dict[str, Any]):
        self.outputs, self.batch = outputs, batch
        self.reweight, self.coarse_mask_px, self.triplet_args = reweight, coarse_mask_px, triplet_args
        self.qmask: torch.Tensor = batch["query_mask"]
        self.query0 = sanitize(batch["query0"], self.qmask)
        self.F: torch.Tensor = batch["F"]
        self.levels = ("coarse", "fine") if "xy1_c" in outputs else ("fine",)
        center = outputs.get("center1_f", outputs.get("xy1_c"))
        self.use_cmask = "coarse" in self.levels and coarse_mask_px is not None and center is not None
        self.center, self.c_ok = center, (finite_rows(center) if self.use_cmask else None)
        self._pose: dict[str, dict[str, torch.Tensor]] = {}

    # --------------------------------------------------------------------------------------------- masks
    @cached_property
    def gt_mask(self) -> torch.Tensor:
        """``(B, N)``: valid queries with a known ground-truth match (``gt_mask`` and the pair's ``has_gt``)."""
        m = self.qmask & self.batch["gt_mask"].bool()
        if "has_gt" in self.batch:
            m = m & self.batch["has_gt"].bool()[:, None]
        return m

    @cached_property
    def gt1(self) -> torch.Tensor:
        return sanitize(self.batch["gt1"], self.gt_mask)

    @cached_property
    def pose_fine_mask(self) -> torch.Tensor:
        if not self.use_cmask:
            return self.qmask
        d_c = epipolar_distance(sanitize(self.center.detach(), self.c_ok), self.F, self.query0)
        return self.qmask & self.c_ok & (d_c <= self.coarse_mask_px)

    @cached_property
    def gt_fine_mask(self) -> torch.Tensor:
        if not self.use_cmask:
            return self.gt_mask
        d_c = safe_norm(sanitize(self.center.detach(), self.c_ok).float() - self.gt1.float())
        return self.gt_mask & self.c_ok & (d_c <= self.coarse_mask_px)

    def fine_mask(self, kind: str) -> torch.Tensor:
        return {"pose": lambda: self.pose_fine_mask, "gt": lambda: self.gt_fine_mask}[kind]()

    def pose(self, level: str) -> dict[str, torch.Tensor]:
        """The epipolar and cycle terms of ``level`` (one computation shared by both terms)."""
        if level not in self._pose:
            s = LEVEL_SUFFIX[level]
            o = self.outputs
            mask = self.pose_fine_mask if level == "fine" else self.qmask
            self._pose[level] = pose_level_terms(o[f"xy1_{s}"], o[f"std1_{s}"], o.get(f"xy0_{s}_cycle"),
                                                 self.query0, self.F, mask, self.reweight)
        return self._pose[level]


# ------------------------------------------------------------------------------------------------- the terms
@register_term("epipolar", fine_mask="pose")
def _epipolar(ctx: LossContext, level: str) -> torch.Tensor:
    return ctx.pose(level)["epipolar"]


@register_term("cycle", fine_mask="pose")
def _cycle(ctx: LossContext, level: str) -> torch.Tensor:
    t = ctx.pose(level)
    if "cycle" not in t:
        raise ValueError(f"the cycle term needs outputs['xy0_{LEVEL_SUFFIX[level]}_cycle']")
    return t["cycle"]


@register_term("gt_l2", needs_gt=True, fine_mask="gt")
def _gt_l2(ctx: LossContext, level: str) -> torch.Tensor:
    s = LEVEL_SUFFIX[level]
    mask = ctx.gt_fine_mask if level == "fine" else ctx.gt_mask
    val, _ = gt_l2_level_term(ctx.outputs[f"xy1_{s}"], ctx.outputs[f"std1_{s}"], ctx.gt1, mask, ctx.reweight)
    return val


@register_term("triplet", needs_gt=True)
def _triplet(ctx: LossContext, level: str) -> torch.Tensor:
    if "feats0" not in ctx.outputs or "feats1" not in ctx.outputs:
        raise ValueError("the triplet term needs outputs['feats0'] and outputs['feats1'] (the descriptor maps)")
    return triplet_level_term(ctx.outputs["feats0"][level], ctx.outputs["feats1"][level], ctx.query0, ctx.gt1,
                              ctx.gt_mask, _STRIDES[level], **ctx.triplet_args)
