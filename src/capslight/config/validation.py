"""The semantic checks of a training config: what a type cannot express (a negative lr, an unknown backbone, a
window larger than the fine map). :func:`validate` runs before any data is read and raises one ``ValueError`` that
names every key at fault, each once. It reads a composed DictConfig or a :class:`~capslight.config.schema.TrainConfig`
alike (attribute access), so this module imports neither Hydra nor OmegaConf.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import fields, is_dataclass
from typing import Any

from capslight.config.schema import BACKBONES, LOGGER_SETS, TERM_NAMES, cfg_get
from capslight.descriptor_layout import check_coarse_weight, check_descriptor_scales

__all__ = ["validate", "max_time_seconds"]


def _image_size_errors(key: str, size: list[int]) -> list[str]:
    """An image size ``[H, W]`` the network trains on (``data.image_size``, ``curriculum.image_size_start``)."""
    if len(size) != 2:
        return [f"{key}={size} must be [H, W] (two values: height, width)"]
    h, w = size
    if h < 32 or w < 32 or h % 16 or w % 16:
        return [f"{key}={size} must be multiples of 16, at least 32"]
    return []


def _switch_step_errors(key: str, step_key: str, at: int, steps: int, what: str) -> list[str]:
    """A curriculum switch (``curriculum.<key>``) placed at ``curriculum.<step_key>`` must fall inside the run."""
    if steps < 1:
        return [f"curriculum.{key}: the switch is placed by trainer.max_steps, which is {steps}: set it"]
    if not 0 < at < steps:
        return [f"curriculum.{step_key}={at} must be in (0, trainer.max_steps={steps}): move it inside the run, or "
                f"turn {what} off (curriculum.{key}=null)"]
    return []


def validate(cfg: Any) -> None:
    """Semantic checks of a training config (a composed DictConfig or a
    :class:`~capslight.config.schema.TrainConfig`) that run before any data is read. Raises ``ValueError`` naming
    each key at fault."""
    c = cfg
    errors: list[str] = []
    if c.model.backbone.name not in BACKBONES:
        errors.append(f"model.backbone.name={c.model.backbone.name!r} is not one of {BACKBONES}")
    if c.model.matching.similarity not in ("correlation", "neg_distance"):
        errors.append(f"model.matching.similarity={c.model.matching.similarity!r} is not correlation|neg_distance")
    if c.model.matching.window_center not in ("argmax", "expectation"):
        errors.append(f"model.matching.window_center={c.model.matching.window_center!r} is not argmax|expectation")
    if not 0 < c.model.matching.window_frac <= 1:
        errors.append(f"model.matching.window_frac={c.model.matching.window_frac} must be in (0, 1] (the window "
                      "cannot be larger than the fine map)")
    if not 0 < c.model.matching.temperature < math.inf:
        errors.append(f"model.matching.temperature={c.model.matching.temperature} must be a finite number > 0")
    if c.model.matching.window_impl not in ("auto", "dense", "lowmem"):
        errors.append(f"model.matching.window_impl={c.model.matching.window_impl!r} is not auto|dense|lowmem")
    if c.model.matching.window_dense_max_elems < 0:
        errors.append(f"model.matching.window_dense_max_elems={c.model.matching.window_dense_max_elems} must be "
                      ">= 0")
    from capslight.models.backbone import COARSE_STRIDES, layer3_blocks_error  # here: it loads torch

    if c.model.backbone.name in BACKBONES:
        problem = layer3_blocks_error(c.model.backbone.name, c.model.backbone.layer3_blocks)
        if problem:
            errors.append(problem)

    if c.model.coarse_stride not in COARSE_STRIDES:
        errors.append(f"model.coarse_stride={c.model.coarse_stride} is not one of {'|'.join(map(str, COARSE_STRIDES))}")
    elif c.model.coarse_stride != 16 and cfg_get(c.supervision.terms, "triplet") is not None:
        # losses/terms.py samples the triplet term's coarse map at the fixed stride 16
        errors.append(f"model.coarse_stride={c.model.coarse_stride}: the triplet term supports only stride 16")
    if c.model.pixel_convention not in ("capslight", "reference"):
        errors.append(f"model.pixel_convention={c.model.pixel_convention!r} is not one of capslight|reference")
    if c.model.matching.variance not in ("two_pass", "one_pass"):
        errors.append(f"model.matching.variance={c.model.matching.variance!r} is not one of two_pass|one_pass")
    elif c.model.matching.variance == "one_pass" and c.model.matching.std_mode != "reference":
        errors.append("model.matching.variance=one_pass is the authors' form of std_mode=reference; "
                      f"model.matching.std_mode={c.model.matching.std_mode!r}")
    if c.model.input_norm not in ("imagenet", "instance"):
        errors.append(f"model.input_norm={c.model.input_norm!r} is not one of imagenet|instance")
    if c.model.coarse_source not in ("layer3", "decoder"):
        errors.append(f"model.coarse_source={c.model.coarse_source!r} is not one of layer3|decoder")
    elif c.model.coarse_source == "decoder" and c.model.coarse_stride != 8:
        errors.append(f"model.coarse_source=decoder needs model.coarse_stride=8 (got {c.model.coarse_stride})")
    try:
        check_coarse_weight("model.descriptor_coarse_weight", c.model.descriptor_coarse_weight)
    except ValueError as e:
        errors.append(str(e))
    try:
        check_descriptor_scales("model.descriptor_scales", c.model.descriptor_scales)
    except ValueError as e:
        errors.append(str(e))
    errors += _supervision_errors(c.supervision, c.ablation)
    errors += _reference_switch_errors(c)
    if not 0 < c.optim.lr < math.inf:  # written so that NaN fails too (every comparison with NaN is False)
        errors.append(f"optim.lr={c.optim.lr} must be a finite number > 0")
    if not 0 <= c.optim.weight_decay < math.inf:
        errors.append(f"optim.weight_decay={c.optim.weight_decay} must be a finite number >= 0")
    if c.optim.lr_step <= 0 or not 0 < c.optim.lr_gamma <= 1:
        errors.append(f"optim.lr_step={c.optim.lr_step} must be > 0 and optim.lr_gamma={c.optim.lr_gamma} in (0, 1]")
    errors += _lever_errors(c)
    size = list(c.data.image_size)
    errors += _image_size_errors("data.image_size", size)
    h, w = size if len(size) == 2 else (256, 256)  # a bad size is named above: go on with the other checks
    cj = c.data.color_jitter
    for k in ("brightness", "contrast", "saturation"):
        if not 0 <= getattr(cj, k) < math.inf:
            errors.append(f"data.color_jitter.{k}={getattr(cj, k)} must be >= 0")
    if not 0 <= cj.hue <= 0.5:
        errors.append(f"data.color_jitter.hue={cj.hue} must be in [0, 0.5] (a fraction of the hue circle)")
    if not 0 <= cj.p <= 1:
        errors.append(f"data.color_jitter.p={cj.p} must be in [0, 1]")
    errors += _trainer_errors(c.trainer)
    if c.data.num_queries <= 0:
        errors.append(f"data.num_queries={c.data.num_queries} must be > 0")
    if any(not str(g).strip() for g in c.data.extra_train_shards):  # "" would mean the working folder
        errors.append(f"data.extra_train_shards={list(c.data.extra_train_shards)} has an empty entry")
    if c.data.query_pruning not in ("exact", "reference"):
        errors.append(f"data.query_pruning={c.data.query_pruning!r} must be exact|reference")
    if not 0 <= c.data.sift_fraction <= 1:
        errors.append(f"data.sift_fraction={c.data.sift_fraction} must be in [0, 1]")
    if c.data.batch_size <= 0:
        errors.append(f"data.batch_size={c.data.batch_size} must be > 0")
    if not 0 <= c.data.max_bad_fraction <= 1:
        errors.append(f"data.max_bad_fraction={c.data.max_bad_fraction} must be in [0, 1]")
    if not 0 < c.data.depth_rel_tol < math.inf:
        errors.append(f"data.depth_rel_tol={c.data.depth_rel_tol} must be a finite number > 0")
    if c.data.max_rotation_deg is not None and not 0 < c.data.max_rotation_deg < math.inf:
        errors.append(f"data.max_rotation_deg={c.data.max_rotation_deg} must be > 0 (degrees) or null")
    if c.logger.name not in LOGGER_SETS:
        errors.append(f"logger.name={c.logger.name!r} is not {'|'.join(LOGGER_SETS)}")
    fine_hw = (h // 4, w // 4)
    frac = c.model.matching.window_frac
    win = max(1, round(min(fine_hw) * frac)) if 0 < frac <= 1 else 1  # else named above
    if win > min(fine_hw):
        errors.append(f"fine window {win} is larger than the fine map {fine_hw}")
    named = "\n".join(errors)
    errors += [e for key, e in _nonfinite_errors(c) if f"{key}=" not in named]  # each key named once
    if errors:
        raise ValueError("invalid config:\n  " + "\n  ".join(errors))


def _float_leaves(node: Any, prefix: str = ""):
    """``(dotted key, value)`` for each float of a config given as a DictConfig, a dataclass or plain containers,
    lists included (``evaluation.thresholds.1``). A leaf whose interpolation cannot be resolved here (e.g.
    ``${hydra:...}`` outside a Hydra run) is skipped: it is no number."""
    if isinstance(node, Mapping):  # a dict or a DictConfig (a Mapping too)
        keys = list(node.keys())
    elif isinstance(node, Sequence) and not isinstance(node, str | bytes):  # a list, tuple or ListConfig
        keys = list(range(len(node)))
    elif is_dataclass(node):
        keys = [f.name for f in fields(node)]
    else:
        if isinstance(node, float):
            yield prefix[:-1], node
        return
    for k in keys:
        try:
            v = getattr(node, k) if is_dataclass(node) else node[k]
        except Exception:  # an unresolvable interpolation
            continue
        yield from _float_leaves(v, f"{prefix}{k}.")


def _nonfinite_errors(c: Any) -> list[tuple[str, str]]:
    """``(key, message)`` for every float of the config that is NaN or infinite: no hyper-parameter means
    anything at either (null switches a quantity off), and NaN passes a range check that compares, then fails
    inside training with a message that names no key."""
    return [(k, f"{k}={v} must be a finite number") for k, v in _float_leaves(c) if not math.isfinite(v)]


def _lever_errors(c: Any) -> list[str]:
    """The training levers (lr schedule, EMA, window curriculum) and the learning curve."""
    errors = []
    o = c.optim
    if o.schedule not in ("step", "cosine", "cooldown"):
        errors.append(f"optim.schedule={o.schedule!r} is not step|cosine|cooldown")
    elif o.schedule in ("cosine", "cooldown") and c.trainer.max_steps < 1:
        errors.append(f"optim.schedule={o.schedule} decays to trainer.max_steps, which is {c.trainer.max_steps}: "
                      "set it")
    if not 0 < o.cooldown_frac <= 1:
        errors.append(f"optim.cooldown_frac={o.cooldown_frac} must be in (0, 1]")
    if o.warmup_steps < 0:
        errors.append(f"optim.warmup_steps={o.warmup_steps} must be >= 0")
    if not 0 <= o.min_lr_frac <= 1:
        errors.append(f"optim.min_lr_frac={o.min_lr_frac} must be in [0, 1]")
    if o.ema_decay is not None and not 0 < o.ema_decay < 1:
        errors.append(f"optim.ema_decay={o.ema_decay} must be in (0, 1) or null")
    cur = cfg_get(c, "curriculum")
    if cur is not None and cur.window_frac_start is not None:
        if not 0 < cur.window_frac_start <= 1:
            errors.append(f"curriculum.window_frac_start={cur.window_frac_start} must be in (0, 1] or null")
        if cur.steps < 1:
            errors.append(f"curriculum.steps={cur.steps} must be >= 1 when curriculum.window_frac_start is set")
        if not c.model.coarse_to_fine:
            errors.append("curriculum.window_frac_start: a single-scale net (model.coarse_to_fine=false) has no "
                          "fine window")
    if cur is not None and cfg_get(cur, "input_norm_to") is not None:
        at, steps = cur.input_norm_switch_step, c.trainer.max_steps
        if cur.input_norm_to not in ("imagenet", "instance"):
            errors.append(f"curriculum.input_norm_to={cur.input_norm_to!r} is not one of imagenet|instance|null")
        elif cur.input_norm_to == c.model.input_norm:
            errors.append(f"curriculum.input_norm_to={cur.input_norm_to!r} is model.input_norm already: nothing "
                          "to switch to (null turns the switch off)")
        errors += _switch_step_errors("input_norm_to", "input_norm_switch_step", at, steps, "the switch")
    start = None if cur is None else cfg_get(cur, "image_size_start")
    if start is not None:
        at, steps = cur.image_size_switch_step, c.trainer.max_steps
        start = list(start)
        size_errors = _image_size_errors("curriculum.image_size_start", start)
        errors += size_errors
        if not size_errors and start == list(c.data.image_size):
            errors.append(f"curriculum.image_size_start={start} is data.image_size already: nothing to switch "
                          "from (null turns progressive resizing off)")
        errors += _switch_step_errors("image_size_start", "image_size_switch_step", at, steps,
                                      "progressive resizing")
    e = c.evaluation
    if cfg_get(e, "checkpoint", "best") not in ("best", "last"):
        errors.append(f"evaluation.checkpoint={e.checkpoint!r} is not one of best|last")
    if e.curve_every_n_steps is not None and e.curve_every_n_steps < 0:
        errors.append(f"evaluation.curve_every_n_steps={e.curve_every_n_steps} must be >= 0 (0: off) or null")
    if e.curve_pairs < 1 or e.curve_num_keypoints < 8:
        errors.append(f"evaluation.curve_pairs={e.curve_pairs} must be >= 1 and evaluation.curve_num_keypoints="
                      f"{e.curve_num_keypoints} >= 8")
    return errors


def _trainer_errors(t: Any) -> list[str]:
    """The trainer's counts and intervals (Lightning would fail on them only after start, or divide by zero)."""
    errors = []
    vci = t.val_check_interval
    if isinstance(vci, bool) or not isinstance(vci, int | float):
        errors.append(f"trainer.val_check_interval={vci!r} must be a number of steps (int) or a fraction (float)")
    elif isinstance(vci, int) and vci < 1 or isinstance(vci, float) and not 0 < vci <= 1:
        errors.append(f"trainer.val_check_interval={vci} must be a step count >= 1 or a fraction in (0, 1]")
    for k in ("accumulate_grad_batches", "log_every_n_steps", "num_nodes"):
        if getattr(t, k) < 1:
            errors.append(f"trainer.{k}={getattr(t, k)} must be >= 1")
    if t.max_steps == 0 or t.max_steps < -1:
        errors.append(f"trainer.max_steps={t.max_steps} must be >= 1 (or -1: no step limit)")
    if t.check_val_every_n_epoch is not None and t.check_val_every_n_epoch < 1:
        errors.append(f"trainer.check_val_every_n_epoch={t.check_val_every_n_epoch} must be >= 1 or null")
    if t.gradient_clip_val is not None and t.gradient_clip_val < 0:
        errors.append(f"trainer.gradient_clip_val={t.gradient_clip_val} must be >= 0 or null")
    if t.max_time is not None and max_time_seconds(t.max_time) is None:
        errors.append(f"trainer.max_time={t.max_time!r} must be DD:HH:MM:SS (e.g. 00:00:15:30) with a positive "
                      "total, or null")
    return errors


def max_time_seconds(value: Any) -> float | None:
    """Seconds of a ``trainer.max_time`` string ``DD:HH:MM:SS`` (Lightning's format); None when it is not one."""
    parts = str(value).split(":")
    if len(parts) != 4 or not all(p.isdigit() for p in parts):
        return None
    d, h, m, sec = (int(p) for p in parts)
    total = ((d * 24 + h) * 60 + m) * 60 + sec
    return float(total) if total > 0 else None


def _supervision_errors(sup: Any, ablation: Any) -> list[str]:
    """The terms: weights finite and >= 0, at least one left after the ablation, and every term the ablation
    drops present in the supervision (else the ablation is a no-op under its name)."""
    terms = {k: cfg_get(sup.terms, k) for k in TERM_NAMES}
    have = [k for k, v in terms.items() if v is not None]
    errors = [f"supervision.terms.{k}={v} must be a finite weight >= 0" for k, v in terms.items()
              if v is not None and not 0 <= v < float("inf")]
    drop = list(cfg_get(ablation, "drop_terms", None) or [])
    for k in drop:
        if k not in TERM_NAMES:
            errors.append(f"ablation.drop_terms: {k!r} is not a loss term (one of {TERM_NAMES})")
        elif k not in have:
            errors.append(f"ablation.drop_terms: ablation {ablation.name!r} removes the {k!r} term, which "
                          f"supervision {sup.name!r} does not have (its terms: {', '.join(have) or 'none'}): it "
                          "would train the unablated model")
    if not [k for k in have if k not in drop]:
        errors.append(f"supervision.terms: supervision {sup.name!r} has no loss term left (terms: {have}, "
                      f"ablation.drop_terms: {drop})")
    return errors


def _reference_switch_errors(c: Any) -> list[str]:
    """The model's reference-fidelity switches (docs/reference-differences.md)."""
    errors = []
    choices = {"model.matching.std_mode": (c.model.matching.std_mode, ("total_px", "reference")),
               "model.matching.cycle": (c.model.matching.cycle, ("capslight", "reference")),
               "model.matching.window": (c.model.matching.window, ("grid", "reference")),
               "model.decoder": (c.model.decoder, ("light", "reference")),
               "model.pair_batchnorm": (c.model.pair_batchnorm, ("joint", "separate")),
               "model.test_fine_search": (c.model.test_fine_search, ("window", "full")),
               "supervision.masks": (c.supervision.masks, ("capslight", "reference")),
               "supervision.cycle_weights": (c.supervision.cycle_weights, ("epipolar", "reference")),
               "supervision.weight_norm": (c.supervision.weight_norm, ("pair", "batch")),
               "supervision.norm_guard": (c.supervision.norm_guard, ("smooth", "reference"))}
    for key, (value, allowed) in choices.items():
        if value not in allowed:
            errors.append(f"{key}={value!r} is not one of {'|'.join(allowed)}")
    sup = c.supervision
    if not 0 < sup.fine_mask_frac <= 1:
        errors.append(f"supervision.fine_mask_frac={sup.fine_mask_frac} must be in (0, 1]")
    if sup.cycle_max_px is not None and not 0 < sup.cycle_max_px < math.inf:
        errors.append(f"supervision.cycle_max_px={sup.cycle_max_px} must be > 0 or null")
    for k in ("coarse_weight", "fine_weight"):
        if not 0 <= getattr(sup, k) < math.inf:
            errors.append(f"supervision.{k}={getattr(sup, k)} must be a finite weight >= 0")
    if sup.coarse_mask_px is not None and not 0 < sup.coarse_mask_px < math.inf:
        errors.append(f"supervision.coarse_mask_px={sup.coarse_mask_px} must be > 0 (pixels) or null")
    if not 0 < sup.std_floor < math.inf:
        errors.append(f"supervision.std_floor={sup.std_floor} must be > 0")
    if c.model.matching.window == "reference" and 0 < c.model.matching.window_frac <= 1:
        fh, fw = c.data.image_size[0] // 4, c.data.image_size[1] // 4
        f = c.model.matching.window_frac
        if min(int(f * fh), int(f * fw)) < 2:
            errors.append(f"model.matching.window=reference: window_frac={f} gives {int(f * fh)}x{int(f * fw)} "
                          f"samples on the {fh}x{fw} fine map of data.image_size; at least 2 per side")
    return errors
