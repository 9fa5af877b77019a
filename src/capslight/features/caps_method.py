"""CAPS as a feature method: :class:`capslight.features.caps.CAPS` descriptors at any detector's keypoints."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from capslight.features.methods import FeatureMethod, MethodConfig, file_fingerprint, register_method
from capslight.models.caps_net import DESCRIPTOR_LEVELS, descriptor_levels

__all__ = ["CapsConfig", "CapsMethod"]


@dataclass
class CapsConfig(MethodConfig):
    ckpt: str | None = None  # capslight checkpoint (not needed when a CAPS object is given)
    device: str = "cpu"
    # the levels of the descriptor: None or [coarse, fine] (the paper's concatenation), [coarse] or [fine]
    levels: list[str] | None = None


@register_method("caps")
class CapsMethod(FeatureMethod):
    """CAPS descriptors at the keypoints of ``detector``; ``caps`` (a ``CAPS``) or ``cfg.ckpt`` gives the net.

    :meth:`level` views one level of the coarse || fine descriptor as its own method, a slice of this method's
    descriptor, so that one network pass per image serves all rows (the per-level rows of ``make train``).
    """

    Config = CapsConfig

    def __init__(self, cfg: CapsConfig | None = None, caps=None, **options):
        super().__init__(cfg, **options)
        cfg = self.cfg
        self.levels = descriptor_levels(cfg.levels)  # None: coarse + fine (the paper's)
        if caps is None:
            if cfg.ckpt is None:
                raise ValueError("method 'caps' needs ckpt=<path to a capslight checkpoint>")
            from capslight.features.caps import CAPS

            caps = CAPS.from_checkpoint(cfg.ckpt, device=cfg.device)
        self.caps = caps
        # (image, keypoints, descriptors) of the last two describe calls. The shards benchmark hands every method the
        # same image and keypoint arrays, image 0 then image 1 of a pair, and the level views repeat both calls:
        # remembering two calls (holding the arrays keeps their identities from being reused) lets the level views
        # cost no forward pass.
        self._recent: deque[tuple] = deque(maxlen=2)

    def _describe(self, image, xy):
        for im, pts, desc in self._recent:
            if im is image and pts is xy:
                return desc
        # the default passes levels=None: both levels, or the fine one alone for a net without the coarse level
        levels = None if self.levels == DESCRIPTOR_LEVELS else self.levels
        desc = self.caps.extract(image, keypoints=np.asarray(xy, np.float32), levels=levels)["descriptors"]
        self._recent.append((image, xy, desc))
        return desc

    def describe(self, image, keypoints):
        if self.cfg.resize is None:  # keep the caller's arrays (the identities the memo keys on)
            return self._describe(image, keypoints)
        return super().describe(image, keypoints)

    def level(self, level: str) -> _CapsLevel:
        return _CapsLevel(self, level)

    def _config(self) -> dict[str, Any]:
        return {"detector": self.cfg.detector, "ckpt": file_fingerprint(self.cfg.ckpt) if self.cfg.ckpt else None,
                # only a non-default choice enters the cache key, so caches of the paper's descriptor stay valid
                **({"levels": list(self.levels)} if self.levels != DESCRIPTOR_LEVELS else {}),
                **self._sp_config()}


class _CapsLevel(FeatureMethod):
    """One level of a coarse || fine :class:`CapsMethod` (each level is unit-norm in it, scaled by 1/sqrt(2);
    ``CAPSNet.describe``): the slice times sqrt(2)."""

    Config = CapsConfig

    def __init__(self, parent: CapsMethod, level: str):
        if parent.levels != DESCRIPTOR_LEVELS:
            raise ValueError(f"level views need the coarse || fine descriptor; the method has {parent.levels}")
        super().__init__(parent.cfg)
        self.parent, self.level_name = parent, level
        self.name = f"{parent.name}[{level}]"
        cc = parent.caps.net.net.coarse_dim
        self._slice = slice(0, cc) if level == "coarse" else slice(cc, None)

    def describe(self, image, keypoints):
        return self.parent.describe(image, keypoints)[:, self._slice] * np.float32(np.sqrt(2))

    def _describe(self, image, xy):
        return self.parent._describe(image, xy)[:, self._slice] * np.float32(np.sqrt(2))

    def _config(self) -> dict[str, Any]:
        return {**self.parent._config(), "level": self.level_name}
