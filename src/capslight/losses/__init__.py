"""capslight.losses: camera-pose (epipolar + cycle), ground-truth L2 and triplet supervision.

``build_loss(cfg.supervision)`` returns the :class:`CAPSLoss` of ``cfg.supervision.name``; call it as
``loss(outputs, batch) -> dict`` (see ``docs/contracts.md``, "Loss outputs").
"""

from __future__ import annotations

from typing import Any

from capslight.losses.caps_loss import SUPERVISION_TERMS, CAPSLoss
from capslight.losses.epipolar import cycle_distance, epipolar_distance, pose_level_terms
from capslight.losses.gt_l2 import gt_l2_level_term
from capslight.losses.triplet import triplet_level_term

__all__ = ["build_loss", "CAPSLoss", "SUPERVISION_TERMS", "epipolar_distance", "cycle_distance",
           "pose_level_terms", "gt_l2_level_term", "triplet_level_term"]


def build_loss(cfg: Any) -> CAPSLoss:
    """The loss module of a :class:`capslight.config.SupervisionConfig` (or a DictConfig / dict with its keys)."""
    return CAPSLoss.from_config(cfg)
