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

Switches toward the authors' implementation (:class:`LossSwitches`, ``supervision.*``; the defaults are
capslight's, ``docs/reference-differences.md`` has the list). With ``masks = reference`` the pose terms use the
authors' masks, with ``S`` the shorter image side and ``d_c``, ``d_f`` the distances of the coarse and fine
*expectations* to the epipolar line:

==============  ======================================  ==============================================
level           epipolar term                           cycle term
==============  ======================================  ==============================================
coarse          ``d_c < 0.5 S``                         ``d_c < 0.025 S``
fine            ``d_f < 0.5 S`` and                     ``d_f < 0.025 S``
                ``d_c < fine_mask_frac * S``
==============  ======================================  ==============================================

(capslight's: the coarse level unmasked, the fine level ``coarse_mask_px`` around the window centre, the cycle
term with the epipolar term's mask.) The GT terms keep capslight's masks (the authors have none). Also:
``cycle_max_px`` (cycle distances at or above it count 0), ``cycle_weights = reference`` (``1 / (sigma
sigma_cycle)``, where sigma_cycle is the backward match's std), ``weight_norm = batch`` (the ``1 / sigma`` weights
normalised over the whole batch), ``std_floor``, ``scale_by_image_side`` (every pixel term divided by the longer
image side) and ``norm_guard = reference`` (the epipolar line divided by ``max(|normal|, 1e-8)`` and the plain
cycle norm, instead of ``sqrt(. + 1e-12)`` in both). One cycle weight serves both levels
(``supervision.terms.cycle``), as in the authors' code, whose ``w_cycle_fine`` option is read nowhere.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import torch

from capslight.losses.common import STD_FLOOR, WEIGHT_NORMS, finite_rows, safe_norm, sanitize
from capslight.losses.epipolar import NORM_GUARDS, epipolar_distance, pose_level_terms
from capslight.losses.gt_l2 import gt_l2_level_term
from capslight.losses.triplet import triplet_level_term
from capslight.models.backbone import COARSE_STRIDE, FINE_STRIDE

__all__ = ["LossTerm", "LossContext", "LossSwitches", "TERMS", "register_term", "LEVEL_SUFFIX", "MASKS",
           "CYCLE_WEIGHTS", "REF_EPIPOLAR_FRAC", "REF_CYCLE_FRAC"]

LEVEL_SUFFIX = {"coarse": "c", "fine": "f"}
_STRIDES = {"coarse": COARSE_STRIDE, "fine": FINE_STRIDE}
MASKS = ("capslight", "reference")
CYCLE_WEIGHTS = ("epipolar", "reference")
REF_EPIPOLAR_FRAC = 0.5  # masks=reference: both epipolar terms need d < this * shorter side (the authors' value)
REF_CYCLE_FRAC = 0.025  # masks=reference: the cycle terms need d < this * shorter side (the authors' value)


@dataclass(frozen=True)
class LossSwitches:
    """The pose loss's switches toward the authors' implementation (fields of ``supervision``; defaults are
    capslight's). ``ValueError`` naming the key for a bad value."""

    masks: str = "capslight"  # capslight | reference (the table in the module docstring)
    fine_mask_frac: float = 0.125  # masks=reference: the fine level needs d_c < fine_mask_frac * shorter side
    cycle_max_px: float | None = None  # cycle distances >= this (pixels) count 0; None: no limit
    cycle_weights: str = "epipolar"  # epipolar: the epipolar term's weights | reference: 1 / (sigma sigma_cycle)
    weight_norm: str = "pair"  # pair | batch (capslight.losses.common.weighted_mean)
    std_floor: float = STD_FLOOR  # sigma is clamped at this before 1 / sigma
    scale_by_image_side: bool = False  # every pixel term divided by the longer image side
    norm_guard: str = "smooth"  # smooth: sqrt(. + 1e-12) in both norms | reference: the authors' forms

    def __post_init__(self) -> None:
        for key, allowed in (("masks", MASKS), ("cycle_weights", CYCLE_WEIGHTS), ("weight_norm", WEIGHT_NORMS),
                             ("norm_guard", NORM_GUARDS)):
            if getattr(self, key) not in allowed:
                raise ValueError(f"supervision.{key}={getattr(self, key)!r} is not one of {'|'.join(allowed)}")
        if not 0 < self.fine_mask_frac <= 1:
            raise ValueError(f"supervision.fine_mask_frac={self.fine_mask_frac} must be in (0, 1]")
        if self.cycle_max_px is not None and not 0 < self.cycle_max_px < float("inf"):
            raise ValueError(f"supervision.cycle_max_px={self.cycle_max_px} must be > 0 or null")
        if not 0 < self.std_floor < float("inf"):
            raise ValueError(f"supervision.std_floor={self.std_floor} must be > 0")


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
        coarse_mask_px: the fine-level coarse mask radius in pixels, or None (off; ``masks = capslight`` only).
        triplet_args: ``margin``, ``neg_radius_px``, ``num_neg`` of the triplet term.
        switches: :class:`LossSwitches` (default: capslight's behaviour).
    """

    def __init__(self, outputs: dict[str, Any], batch: dict[str, Any], reweight: bool,
                 coarse_mask_px: float | None, triplet_args: dict[str, Any], switches: LossSwitches | None = None):
        self.outputs, self.batch = outputs, batch
        self.reweight, self.coarse_mask_px, self.triplet_args = reweight, coarse_mask_px, triplet_args
        self.switches = LossSwitches() if switches is None else switches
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
    def image_hw(self) -> tuple[int, int]:
        """``(H, W)`` of image 0 (the authors use one image size for every threshold and scale)."""
        if "image0" not in self.batch:
            raise ValueError("supervision.masks=reference and supervision.scale_by_image_side need batch['image0'] "
                             f"(its size); batch keys: {sorted(self.batch)}")
        h, w = self.batch["image0"].shape[-2:]
        return int(h), int(w)

    def scaled(self, value: torch.Tensor) -> torch.Tensor:
        """A pixel term divided by the longer image side when ``scale_by_image_side``."""
        return value / max(self.image_hw) if self.switches.scale_by_image_side else value

    @cached_property
    def reference_masks(self) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """``masks = reference``: ``{level: (epipolar mask, cycle mask)}``, each ``(B, N)`` (module docstring)."""
        short = min(self.image_hw)
        dist = {}
        for lvl in self.levels:
            xy = self.outputs[f"xy1_{LEVEL_SUFFIX[lvl]}"]
            ok = self.qmask & finite_rows(xy)
            dist[lvl] = (epipolar_distance(sanitize(xy.detach(), ok), self.F, self.query0, self.switches.norm_guard),
                         ok)
        out = {}
        for lvl, (d, ok) in dist.items():
            epi = ok & (d < REF_EPIPOLAR_FRAC * short)
            if lvl == "fine" and "coarse" in dist:
                d_c, ok_c = dist["coarse"]
                epi = epi & ok_c & (d_c < self.switches.fine_mask_frac * short)
            out[lvl] = (epi, ok & (d < REF_CYCLE_FRAC * short))
        return out

    @cached_property
    def pose_fine_mask(self) -> torch.Tensor:
        if self.switches.masks == "reference":
            return self.reference_masks["fine"][0]
        if not self.use_cmask:
            return self.qmask
        d_c = epipolar_distance(sanitize(self.center.detach(), self.c_ok), self.F, self.query0,
                                self.switches.norm_guard)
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
            s, o, sw = LEVEL_SUFFIX[level], self.outputs, self.switches
            if sw.masks == "reference":
                mask, cycle_mask = self.reference_masks[level]
            else:
                mask, cycle_mask = (self.pose_fine_mask if level == "fine" else self.qmask), None
            cycle_std = None
            if sw.cycle_weights == "reference" and o.get(f"xy0_{s}_cycle") is not None:
                if f"std0_{s}_cycle" not in o:
                    raise ValueError(f"supervision.cycle_weights=reference needs outputs['std0_{s}_cycle'] (the "
                                     f"backward match's std); keys: {sorted(o)}")
                cycle_std = o[f"std1_{s}"] * o[f"std0_{s}_cycle"]
                cycle_mask = mask if cycle_mask is None else cycle_mask
            self._pose[level] = pose_level_terms(
                o[f"xy1_{s}"], o[f"std1_{s}"], o.get(f"xy0_{s}_cycle"), self.query0, self.F, mask, self.reweight,
                cycle_mask=cycle_mask, cycle_std=cycle_std, cycle_max_px=sw.cycle_max_px,
                weight_norm=sw.weight_norm, std_floor=sw.std_floor, population=self.qmask, norm_guard=sw.norm_guard)
        return self._pose[level]


# ------------------------------------------------------------------------------------------------- the terms
@register_term("epipolar", fine_mask="pose")
def _epipolar(ctx: LossContext, level: str) -> torch.Tensor:
    return ctx.scaled(ctx.pose(level)["epipolar"])


@register_term("cycle", fine_mask="pose")
def _cycle(ctx: LossContext, level: str) -> torch.Tensor:
    t = ctx.pose(level)
    if "cycle" not in t:
        raise ValueError(f"the cycle term needs outputs['xy0_{LEVEL_SUFFIX[level]}_cycle']")
    return ctx.scaled(t["cycle"])


@register_term("gt_l2", needs_gt=True, fine_mask="gt")
def _gt_l2(ctx: LossContext, level: str) -> torch.Tensor:
    s = LEVEL_SUFFIX[level]
    mask = ctx.gt_fine_mask if level == "fine" else ctx.gt_mask
    sw = ctx.switches
    val, _ = gt_l2_level_term(ctx.outputs[f"xy1_{s}"], ctx.outputs[f"std1_{s}"], ctx.gt1, mask, ctx.reweight,
                              weight_norm=sw.weight_norm, std_floor=sw.std_floor, population=ctx.gt_mask)
    return ctx.scaled(val)


@register_term("triplet", needs_gt=True)
def _triplet(ctx: LossContext, level: str) -> torch.Tensor:
    if "feats0" not in ctx.outputs or "feats1" not in ctx.outputs:
        raise ValueError("the triplet term needs outputs['feats0'] and outputs['feats1'] (the descriptor maps)")
    return triplet_level_term(ctx.outputs["feats0"][level], ctx.outputs["feats1"][level], ctx.query0, ctx.gt1,
                              ctx.gt_mask, _STRIDES[level], **ctx.triplet_args)
