"""The training objective: the terms of one supervision (``SupervisionConfig.name``) combined over both levels.

==========  ================================================  ==============================================
name        terms                                             ``total``
==========  ================================================  ==============================================
pose        epipolar, cycle (the paper)                       ``sum_l w_l (w_epipolar ep_l + w_cycle cy_l)``
gt_l2       L2 to ``gt1``                                     ``sum_l w_l w_gt gt_l``
triplet     UCN-style triplet (per level)                     ``w_triplet sum_l w_l tri_l``
pose_gt     epipolar, cycle and L2 to ``gt1`` where known     the sum of the above
==========  ================================================  ==============================================

``w_l`` are ``coarse_weight`` and ``fine_weight``; without coarse outputs (``no_c2f``) only the fine level.

Masks. A query enters a level's loss when ``batch["query_mask"]`` is True and its predictions are finite; GT
terms also need ``gt_mask`` (and ``has_gt`` of the pair). **Coarse mask for the fine level**: when the fine
window's centre (``center1_f``, the coarse peak or expectation that placed the window) is farther than
``coarse_mask_px`` from the epipolar line (pose terms) or from ``gt1`` (GT terms), the window can hardly contain
the match, so the fine loss of that query would only teach noise: it is dropped from the fine terms (kept in the
coarse ones). ``mask_fraction`` is the fraction of ``query_mask`` queries that enter the fine pose (or GT) loss.

Diagnostics (detached, plain means over the valid queries): ``std_c``, ``std_f`` (pixels), ``epipolar_px_f``
(fine predictions' distance to the epipolar lines, pixels).
"""

from __future__ import annotations

import inspect
from typing import Any

import torch
from torch import nn

from capslight.config import cfg_get
from capslight.geometry import check_points_inside
from capslight.losses.common import finite_rows, masked_mean, safe_norm, sanitize
from capslight.losses.epipolar import epipolar_distance, pose_level_terms
from capslight.losses.gt_l2 import gt_l2_level_term
from capslight.losses.triplet import triplet_level_term
from capslight.models.backbone import COARSE_STRIDE, FINE_STRIDE

__all__ = ["CAPSLoss", "SUPERVISION_TERMS"]

SUPERVISION_TERMS = {
    "pose": ("epipolar", "cycle"),
    "gt_l2": ("gt",),
    "triplet": ("triplet",),
    "pose_gt": ("epipolar", "cycle", "gt"),
}
_SUFFIX = {"coarse": "c", "fine": "f"}
_STRIDES = {"coarse": COARSE_STRIDE, "fine": FINE_STRIDE}


class CAPSLoss(nn.Module):
    """``loss(outputs, batch) -> dict`` of scalar tensors (``total`` plus every term and diagnostic).

    Args:
        name: ``pose`` | ``gt_l2`` | ``triplet`` | ``pose_gt``.
        The rest: the fields of :class:`capslight.config.SupervisionConfig`.
    """

    def __init__(self, name: str = "pose", w_epipolar: float = 1.0, w_cycle: float = 0.1, w_gt: float = 0.0,
                 w_triplet: float = 0.0, reweight: bool = True, coarse_weight: float = 1.0,
                 fine_weight: float = 1.0, coarse_mask_px: float | None = 32.0, triplet_margin: float = 1.0,
                 triplet_neg_radius_px: float = 16.0, triplet_num_neg: int = 1):
        super().__init__()
        if name not in SUPERVISION_TERMS:
            raise ValueError(f"supervision.name={name!r} is not one of {tuple(SUPERVISION_TERMS)}")
        weights = {"w_epipolar": w_epipolar, "w_cycle": w_cycle, "w_gt": w_gt, "w_triplet": w_triplet,
                   "coarse_weight": coarse_weight, "fine_weight": fine_weight}
        for k, v in weights.items():
            if not v >= 0:
                raise ValueError(f"supervision.{k}={v} must be >= 0")
        if coarse_mask_px is not None and not coarse_mask_px > 0:
            raise ValueError(f"supervision.coarse_mask_px={coarse_mask_px} must be > 0 or null")
        self.name, self.terms = name, SUPERVISION_TERMS[name]
        self.w = {k: float(v) for k, v in weights.items()}
        self.reweight = bool(reweight)
        self.coarse_mask_px = None if coarse_mask_px is None else float(coarse_mask_px)
        self.triplet_args = {"margin": float(triplet_margin), "neg_radius_px": float(triplet_neg_radius_px),
                             "num_neg": int(triplet_num_neg)}

    @classmethod
    def from_config(cls, cfg: Any) -> CAPSLoss:
        """From ``cfg.supervision`` (dataclass, DictConfig or dict)."""
        params = inspect.signature(cls.__init__).parameters
        return cls(**{k: cfg_get(cfg, k, p.default) for k, p in params.items() if k != "self"})

    def extra_repr(self) -> str:
        return f"name={self.name}, terms={self.terms}, weights={self.w}, reweight={self.reweight}"

    # ------------------------------------------------------------------------------------------------ checks
    def _check(self, outputs: dict[str, Any], batch: dict[str, Any]) -> None:
        for key in ("F", "query0", "query_mask"):
            if key not in batch:
                raise ValueError(f"batch has no {key!r} (keys: {sorted(batch)})")
        if "gt" in self.terms or "triplet" in self.terms:
            for key in ("gt1", "gt_mask"):
                if key not in batch:
                    raise ValueError(f"supervision {self.name!r} needs batch[{key!r}]")
        for key in ("xy1_f", "std1_f", "xy0_f_cycle"):
            if key not in outputs:
                raise ValueError(f"outputs has no {key!r} (keys: {sorted(outputs)})")
        q, Fm, qm = batch["query0"], batch["F"], batch["query_mask"]
        if q.ndim != 3 or q.shape[-1] != 2:
            raise ValueError(f"batch['query0'] must be (B, N, 2); got {tuple(q.shape)}")
        b, n = q.shape[:2]
        if Fm.shape != (b, 3, 3):
            raise ValueError(f"batch['F'] must be (B, 3, 3) = {(b, 3, 3)}; got {tuple(Fm.shape)}")
        if not torch.isfinite(Fm).all():
            bad = (~torch.isfinite(Fm).flatten(1).all(1)).nonzero().flatten().tolist()
            raise ValueError(f"batch['F'] is non-finite for pair(s) {bad}")
        if qm.shape != (b, n) or qm.dtype != torch.bool:
            raise ValueError(f"batch['query_mask'] must be a bool (B, N) = {(b, n)}; got {qm.dtype} "
                             f"{tuple(qm.shape)}")
        for key in ("xy1_f", "xy1_c", "xy0_f_cycle", "xy0_c_cycle", "center1_f"):
            if key in outputs and tuple(outputs[key].shape) != (b, n, 2):
                raise ValueError(f"outputs[{key!r}] is {tuple(outputs[key].shape)} but batch['query0'] is "
                                 f"{tuple(q.shape)}")
        for key in ("std1_f", "std1_c"):
            if key in outputs and tuple(outputs[key].shape) != (b, n):
                raise ValueError(f"outputs[{key!r}] is {tuple(outputs[key].shape)}, expected {(b, n)}")
        if "gt1" in batch and ("gt" in self.terms or "triplet" in self.terms):
            if tuple(batch["gt1"].shape) != (b, n, 2) or tuple(batch["gt_mask"].shape) != (b, n):
                raise ValueError(f"batch['gt1'] {tuple(batch['gt1'].shape)} / batch['gt_mask'] "
                                 f"{tuple(batch['gt_mask'].shape)} do not match batch['query0'] {tuple(q.shape)}")
        if "image0" in batch:
            valid = qm & finite_rows(q)
            if (qm & ~valid).any():
                raise ValueError("batch['query0'] has non-finite coordinates where query_mask is True")
            check_points_inside("batch['query0']", sanitize(q, valid), tuple(batch["image0"].shape[-2:]))

    # ----------------------------------------------------------------------------------------------- forward
    def forward(self, outputs: dict[str, Any], batch: dict[str, Any]) -> dict[str, torch.Tensor]:
        self._check(outputs, batch)
        # Distances and the triplet's correlations in float32 even inside a bf16 autocast region.
        with torch.autocast(device_type=batch["F"].device.type, enabled=False):
            return self._forward(outputs, batch)

    def _forward(self, outputs: dict[str, Any], batch: dict[str, Any]) -> dict[str, torch.Tensor]:
        qmask = batch["query_mask"]
        query0 = sanitize(batch["query0"], qmask)
        Fm = batch["F"]
        levels = ("coarse", "fine") if "xy1_c" in outputs else ("fine",)
        lw = {"coarse": self.w["coarse_weight"], "fine": self.w["fine_weight"]}
        gt_mask = None
        if "gt1" in batch and "gt_mask" in batch:
            gt_mask = qmask & batch["gt_mask"].bool()
            if "has_gt" in batch:
                gt_mask = gt_mask & batch["has_gt"].bool()[:, None]
        center = outputs.get("center1_f", outputs.get("xy1_c"))
        use_cmask = "coarse" in levels and self.coarse_mask_px is not None and center is not None
        c_ok = finite_rows(center) if use_cmask else None

        res: dict[str, torch.Tensor] = {}
        total = query0.new_zeros(())
        fine_masks: list[torch.Tensor] = []

        if "epipolar" in self.terms or "cycle" in self.terms:
            pose_fine = qmask
            if use_cmask:
                d_c = epipolar_distance(sanitize(center.detach(), c_ok), Fm, query0)
                pose_fine = qmask & c_ok & (d_c <= self.coarse_mask_px)
            fine_masks.append(pose_fine)
            for lvl in levels:
                s = _SUFFIX[lvl]
                t = pose_level_terms(outputs[f"xy1_{s}"], outputs[f"std1_{s}"], outputs.get(f"xy0_{s}_cycle"),
                                     query0, Fm, pose_fine if lvl == "fine" else qmask, self.reweight)
                res[f"{lvl}/epipolar"], res[f"{lvl}/cycle"] = t["epipolar"], t["cycle"]
                total = total + lw[lvl] * (self.w["w_epipolar"] * t["epipolar"] + self.w["w_cycle"] * t["cycle"])

        if "gt" in self.terms:
            gt1 = sanitize(batch["gt1"], gt_mask)
            gt_fine = gt_mask
            if use_cmask:
                d_c = safe_norm(sanitize(center.detach(), c_ok).float() - gt1.float())
                gt_fine = gt_mask & c_ok & (d_c <= self.coarse_mask_px)
            if "epipolar" not in self.terms:
                fine_masks.append(gt_fine)
            for lvl in levels:
                s = _SUFFIX[lvl]
                val, _ = gt_l2_level_term(outputs[f"xy1_{s}"], outputs[f"std1_{s}"], gt1,
                                          gt_fine if lvl == "fine" else gt_mask, self.reweight)
                res[f"{lvl}/gt_l2"] = val
                total = total + lw[lvl] * self.w["w_gt"] * val

        if "triplet" in self.terms:
            gt1 = sanitize(batch["gt1"], gt_mask)
            trip = query0.new_zeros(())
            for lvl in levels:
                val = triplet_level_term(outputs["feats0"][lvl], outputs["feats1"][lvl], query0, gt1, gt_mask,
                                         _STRIDES[lvl], **self.triplet_args)
                res[f"{lvl}/triplet"] = val
                trip = trip + lw[lvl] * val
            res["triplet"] = trip
            total = total + self.w["w_triplet"] * trip

        # Diagnostics: detached, plain means over the valid queries.
        with torch.no_grad():
            ok_f = qmask & finite_rows(outputs["xy1_f"])
            d_f = epipolar_distance(sanitize(outputs["xy1_f"].detach(), ok_f), Fm, query0)
            res["epipolar_px_f"] = masked_mean(d_f, ok_f)
            res["std_f"] = masked_mean(outputs["std1_f"], qmask & finite_rows(outputs["std1_f"]))
            if "std1_c" in outputs:
                res["std_c"] = masked_mean(outputs["std1_c"], qmask & finite_rows(outputs["std1_c"]))
            n_valid = qmask.sum().clamp_min(1).float()
            fm = fine_masks[0] if fine_masks else qmask
            res["mask_fraction"] = (fm & qmask).sum().float() / n_valid
        res["total"] = total
        return res
