"""capslight.losses: a registry of loss terms (epipolar, cycle, gt_l2, triplet) and their weighted sum.

``build_loss(cfg.supervision, drop_terms=cfg.ablation.drop_terms)`` returns the :class:`CAPSLoss` of the configured
``supervision.terms``; call it as ``loss(outputs, batch) -> dict`` (see ``docs/contracts.md``, "Loss outputs").
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from capslight.losses.caps_loss import DEFAULT_TERMS, CAPSLoss, term_weights
from capslight.losses.epipolar import cycle_distance, epipolar_distance, pose_level_terms
from capslight.losses.gt_l2 import gt_l2_level_term
from capslight.losses.terms import TERMS, LossContext, LossTerm, register_term
from capslight.losses.triplet import triplet_level_term

__all__ = ["build_loss", "CAPSLoss", "TERMS", "DEFAULT_TERMS", "LossTerm", "LossContext", "register_term",
           "term_weights", "epipolar_distance", "cycle_distance", "pose_level_terms", "gt_l2_level_term",
           "triplet_level_term"]


def build_loss(cfg: Any, drop_terms: Iterable[str] = ()) -> CAPSLoss:
    """The loss of a :class:`capslight.config.schema.SupervisionConfig` (or a mapping with its keys), without the
    terms an ablation drops."""
    return CAPSLoss.from_config(cfg, drop_terms=drop_terms)
