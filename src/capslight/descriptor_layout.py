"""The layout of CAPS's test-time descriptor: its levels, their order, and the coarse level's weight.

The descriptor concatenates the unit-norm coarse and fine descriptors at a keypoint (Sec. 3.5 of the paper) as
``[w coarse, fine] / sqrt(w^2 + 1)``, so it is unit-norm for every weight ``w``; the paper's is ``w = 1``.
Torch-free, so that the config checks (``capslight.config``) and the network (``capslight.models.caps_net``)
share one definition.
"""

from __future__ import annotations

import math
import numbers

__all__ = ["DESCRIPTOR_LEVELS", "descriptor_levels", "check_coarse_weight", "check_descriptor_scales", "level_scales"]

DESCRIPTOR_LEVELS = ("coarse", "fine")  # the order of the concatenated test-time descriptor


def descriptor_levels(levels: tuple[str, ...] | list[str] | None) -> tuple[str, ...]:
    """``levels`` checked and put in descriptor order (``None``: both); ``ValueError`` naming a bad choice."""
    if levels is None:
        return DESCRIPTOR_LEVELS
    bad = [k for k in levels if k not in DESCRIPTOR_LEVELS]
    if bad or not levels or len(set(levels)) != len(levels):
        raise ValueError(f"levels={list(levels)}: a non-empty subset of {list(DESCRIPTOR_LEVELS)}, each once")
    return tuple(k for k in DESCRIPTOR_LEVELS if k in levels)


def check_coarse_weight(key: str, weight: float) -> None:
    """``ValueError`` naming ``key`` unless ``weight`` is a finite number > 0 (a zero weight would be the fine
    descriptor with dead dimensions: ``levels=[fine]`` is that descriptor)."""
    if isinstance(weight, bool) or not isinstance(weight, numbers.Real) or not (math.isfinite(weight) and weight > 0):
        raise ValueError(f"{key}={weight!r} must be a finite number > 0 (levels=[fine] for the fine level alone)")


def check_descriptor_scales(key: str, scales) -> tuple[float, ...]:
    """The input scales of the test-time descriptor pyramid, checked and as a tuple; ``ValueError`` naming ``key``
    unless ``scales`` is a non-empty sequence of distinct finite numbers > 0 (``[1.0]``: the paper's one pass)."""
    try:
        values = list(scales)
    except TypeError:
        values = None
    ok = bool(values) and all(not isinstance(v, bool) and isinstance(v, numbers.Real) and math.isfinite(v) and v > 0
                              for v in values)
    if not ok or len(set(float(v) for v in values)) != len(values):
        raise ValueError(f"{key}={scales!r} must be a non-empty list of distinct finite numbers > 0 "
                         "(the input scales of the test-time descriptor; [1.0]: one pass at the given size)")
    return tuple(float(v) for v in values)


def level_scales(coarse_weight: float) -> dict[str, float]:
    """The factor of each unit level in the coarse || fine descriptor (:meth:`CAPSNet.describe`):
    ``w / sqrt(w^2 + 1)`` and ``1 / sqrt(w^2 + 1)`` (both ``1 / sqrt(2)`` at the paper's ``w = 1``)."""
    norm = math.sqrt(coarse_weight * coarse_weight + 1.0)
    return {"coarse": coarse_weight / norm, "fine": 1.0 / norm}
