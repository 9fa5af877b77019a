"""The training objective: ``supervision.terms`` (weights of registered terms, :mod:`capslight.losses.terms`)
summed over both levels.

    total = sum_l w_l * sum_t weight_t * term_t(l)        (w_l: coarse_weight, fine_weight)

The supervision's ``name`` (``pose``, ``gt_l2``, ...) is a label only; what is trained is decided by the terms and
their weights alone. The conf/supervision files are the named recipes: ``pose`` = {epipolar: 1, cycle: 0.1} (the
paper), ``gt_l2`` = {gt_l2: 1}, ``triplet`` = {triplet: 1}, ``pose_gt`` = pose + gt_l2. Without coarse outputs
(``no_c2f``) only the fine level.

Masks. A query enters a level's loss when ``batch["query_mask"]`` is True and its predictions are finite; GT
terms also need ``gt_mask`` (and ``has_gt`` of the pair). The fine level of the pose and GT terms also drops the
queries whose fine window is off (``coarse_mask_px``, see :mod:`capslight.losses.terms`); ``supervision.masks =
reference`` gives the pose terms the authors' masks instead, and the other switches toward the authors'
implementation (``cycle_max_px``, ``cycle_weights``, ``weight_norm``, ``std_floor``, ``scale_by_image_side``) are
the fields of :class:`~capslight.losses.terms.LossSwitches`. ``mask_fraction`` is the
fraction of ``query_mask`` queries that enter the fine loss of the first term with such a mask (pose before GT).

Outputs: ``total``; ``<level>/<term>`` (each unweighted); ``<term>`` = ``sum_l w_l <level>/<term>``; diagnostics
(detached, plain means over the valid queries): ``std_c``, ``std_f`` (pixels), ``epipolar_px_f`` (fine
predictions' distance to the epipolar lines, pixels), ``mask_fraction``.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Iterable, Mapping
from typing import Any

import torch
from torch import nn

from capslight.config.schema import cfg_get
from capslight.geometry import check_points_inside
from capslight.losses.common import STD_FLOOR, finite_rows, masked_mean, sanitize
from capslight.losses.epipolar import epipolar_distance
from capslight.losses.terms import TERMS, LossContext, LossSwitches

__all__ = ["CAPSLoss", "DEFAULT_TERMS", "term_weights"]

DEFAULT_TERMS = {"epipolar": 1.0, "cycle": 0.1}  # the paper's pose supervision (lambda = 0.1, Eq. 3)


def term_weights(terms: Any, drop_terms: Iterable[str] = ()) -> dict[str, float]:
    """``{term: weight}`` of ``supervision.terms`` (a TermsConfig or a mapping; None = absent), in registry order,
    without ``drop_terms`` (an ablation's). Raises ``ValueError`` naming the key for an unknown term, a negative or
    non-finite weight, or nothing left to train."""
    if dataclasses.is_dataclass(terms):
        terms = dataclasses.asdict(terms)
    if not isinstance(terms, Mapping):
        raise ValueError(f"supervision.terms must be a mapping term -> weight; got {terms!r}")
    unknown = [k for k in terms if k not in TERMS]
    if unknown:
        raise ValueError(f"supervision.terms.{unknown[0]}: unknown loss term (known: {', '.join(TERMS)})")
    drop = list(drop_terms)
    for k in drop:
        if k not in TERMS:
            raise ValueError(f"ablation.drop_terms: unknown loss term {k!r} (known: {', '.join(TERMS)})")
    out: dict[str, float] = {}
    for k in TERMS:  # registry order: the same sum whatever the order in the config
        v = terms.get(k)
        if v is None or k in drop:
            continue
        if not float(v) >= 0 or float(v) == float("inf"):
            raise ValueError(f"supervision.terms.{k}={v} must be a finite weight >= 0")
        out[k] = float(v)
    if not out:
        raise ValueError(f"supervision.terms={dict(terms)} minus ablation.drop_terms={drop} leaves no loss term")
    return out


class CAPSLoss(nn.Module):
    """``loss(outputs, batch) -> dict`` of scalar tensors (``total`` plus every term and diagnostic).

    Args:
        terms: ``{term: weight}`` (None = absent), the keys registered in :mod:`capslight.losses.terms`.
        name: a label (logs, repr); it selects nothing.
        drop_terms: terms removed by an ablation (each must be one of ``terms``; checked by
            :func:`capslight.config.validation.validate`).
        The rest: the fields of :class:`capslight.config.schema.SupervisionConfig`.
    """

    def __init__(self, terms: Any = None, name: str = "pose", reweight: bool = True, coarse_weight: float = 1.0,
                 fine_weight: float = 1.0, coarse_mask_px: float | None = 32.0, triplet_margin: float = 1.0,
                 triplet_neg_radius_px: float = 16.0, triplet_num_neg: int = 1, masks: str = "capslight",
                 fine_mask_frac: float = 0.125, cycle_max_px: float | None = None, cycle_weights: str = "epipolar",
                 weight_norm: str = "batch", std_floor: float = STD_FLOOR, scale_by_image_side: bool = False,
                 norm_guard: str = "smooth", drop_terms: Iterable[str] = ()):
        super().__init__()
        self.terms = term_weights(DEFAULT_TERMS if terms is None else terms, drop_terms)
        for k, v in {"coarse_weight": coarse_weight, "fine_weight": fine_weight}.items():
            if not v >= 0:
                raise ValueError(f"supervision.{k}={v} must be >= 0")
        if coarse_mask_px is not None and not coarse_mask_px > 0:
            raise ValueError(f"supervision.coarse_mask_px={coarse_mask_px} must be > 0 or null")
        self.name = name
        self.level_weights = {"coarse": float(coarse_weight), "fine": float(fine_weight)}
        self.reweight = bool(reweight)
        self.coarse_mask_px = None if coarse_mask_px is None else float(coarse_mask_px)
        self.triplet_args = {"margin": float(triplet_margin), "neg_radius_px": float(triplet_neg_radius_px),
                             "num_neg": int(triplet_num_neg)}
        self.needs_gt = any(TERMS[t].needs_gt for t in self.terms)
        self.switches = LossSwitches(
            masks=masks, fine_mask_frac=float(fine_mask_frac),
            cycle_max_px=None if cycle_max_px is None else float(cycle_max_px), cycle_weights=cycle_weights,
            weight_norm=weight_norm, std_floor=float(std_floor), scale_by_image_side=bool(scale_by_image_side),
            norm_guard=norm_guard)

    @classmethod
    def from_config(cls, cfg: Any, drop_terms: Iterable[str] = ()) -> CAPSLoss:
        """From ``cfg.supervision`` (a :class:`~capslight.config.schema.SupervisionConfig` or a mapping with its keys)
        and an ablation's ``drop_terms``."""
        params = inspect.signature(cls.__init__).parameters
        kw = {k: cfg_get(cfg, k, p.default) for k, p in params.items() if k not in ("self", "drop_terms")}
        return cls(**kw, drop_terms=drop_terms)

    def output_keys(self, coarse: bool = True) -> set[str]:
        """The keys of the dict ``forward`` returns (with or without coarse outputs)."""
        levels = ("coarse", "fine") if coarse else ("fine",)
        keys = {"total", "epipolar_px_f", "std_f", "mask_fraction", *self.terms}
        keys |= {f"{lvl}/{t}" for lvl in levels for t in self.terms}
        return keys | ({"std_c"} if coarse else set())

    def extra_repr(self) -> str:
        changed = {k: v for k, v in dataclasses.asdict(self.switches).items()
                   if v != getattr(LossSwitches, k)}  # only the switches away from capslight's defaults
        extra = "".join(f", {k}={v}" for k, v in changed.items())
        return f"name={self.name}, terms={self.terms}, levels={self.level_weights}, reweight={self.reweight}{extra}"

    # ------------------------------------------------------------------------------------------------ checks
    def _check(self, outputs: dict[str, Any], batch: dict[str, Any]) -> None:
        for key in ("F", "query0", "query_mask"):
            if key not in batch:
                raise ValueError(f"batch has no {key!r} (keys: {sorted(batch)})")
        if self.needs_gt:
            for key in ("gt1", "gt_mask"):
                if key not in batch:
                    raise ValueError(f"supervision terms {list(self.terms)} need batch[{key!r}]")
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
        if "gt1" in batch and self.needs_gt:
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
        ctx = LossContext(outputs, batch, self.reweight, self.coarse_mask_px, self.triplet_args, self.switches)
        qmask, query0 = ctx.qmask, ctx.query0
        res: dict[str, torch.Tensor] = {}
        total = query0.new_zeros(())
        for lvl in ctx.levels:
            # per level: sum_t weight_t term_t, then times the level weight (the order keeps the paper's pose loss
            # bit-identical to the former hand-written sum)
            level_sum = None
            for name, weight in self.terms.items():
                val = TERMS[name].fn(ctx, lvl)
                res[f"{lvl}/{name}"] = val
                res[name] = res[name] + self.level_weights[lvl] * val if name in res else \
                    self.level_weights[lvl] * val
                level_sum = weight * val if level_sum is None else level_sum + weight * val
            total = total + self.level_weights[lvl] * level_sum

        # Diagnostics: detached, plain means over the valid queries.
        with torch.no_grad():
            Fm = ctx.F
            ok_f = qmask & finite_rows(outputs["xy1_f"])
            d_f = epipolar_distance(sanitize(outputs["xy1_f"].detach(), ok_f), Fm, query0)
            res["epipolar_px_f"] = masked_mean(d_f, ok_f)
            res["std_f"] = masked_mean(outputs["std1_f"], qmask & finite_rows(outputs["std1_f"]))
            if "std1_c" in outputs:
                res["std_c"] = masked_mean(outputs["std1_c"], qmask & finite_rows(outputs["std1_c"]))
            n_valid = qmask.sum().clamp_min(1).float()
            kinds = [TERMS[t].fine_mask for t in self.terms if TERMS[t].fine_mask is not None]
            fm = ctx.fine_mask("pose" if "pose" in kinds else kinds[0]) if kinds else qmask
            res["mask_fraction"] = (fm & qmask).sum().float() / n_valid
        res["total"] = total
        return res
