"""``init_from=PATH``: start a run from the network weights of a checkpoint (fine-tuning), nothing else.

Unlike ``ckpt_path`` (resume: weights, optimizer, scheduler, step counter, data order), ``init_from`` copies only the
network's tensors (parameters and BatchNorm statistics), read with ``torch.load(weights_only=True)`` so a checkpoint
from elsewhere cannot run code; the optimizer, the learning-rate schedule and the step counter start fresh.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import torch

__all__ = ["InitFromError", "load_init_weights", "network_state", "apply_init_from"]

log = logging.getLogger(__name__)


class InitFromError(ValueError):
    """The ``init_from`` checkpoint is missing, unreadable or does not fit the network; the message names it."""


def network_state(ckpt: Any, path: str | Path) -> dict[str, torch.Tensor]:
    """The ``CAPSNet`` tensors of a loaded checkpoint: a Lightning checkpoint (``state_dict`` with ``net.`` keys)
    or a bare state dict of the network itself."""
    lightning = isinstance(ckpt, dict) and "state_dict" in ckpt
    sd = ckpt["state_dict"] if lightning else ckpt
    if not isinstance(sd, dict) or not sd or not all(isinstance(v, torch.Tensor) for v in sd.values()):
        raise InitFromError(f"init_from={path}: not a checkpoint (expected a Lightning checkpoint with a "
                            "'state_dict' or a state dict of tensors)")
    if lightning:  # CAPSModule keeps the network as its attribute ``net``
        return {k[len("net."):]: v for k, v in sd.items() if k.startswith("net.")}
    return dict(sd)


def _trained_with(ckpt: Any) -> str:
    """The checkpoint's model config, when it has one (a hint for a mismatch message)."""
    try:
        m = ckpt["hyper_parameters"]["cfg"]["model"]
        b = m["backbone"]
        return (f" (the checkpoint was trained with model.backbone.name={b['name']}, coarse_dim={b['coarse_dim']}, "
                f"fine_dim={b['fine_dim']})")
    except (KeyError, TypeError):
        return ""


def load_init_weights(net: torch.nn.Module, path: str | Path) -> dict[str, Any]:
    """Copy the network weights of checkpoint ``path`` into ``net`` (strict: every tensor, every shape).

    Raises :class:`InitFromError` naming the file for a missing or unreadable file and, for a checkpoint of another
    architecture, the missing, unexpected and mis-shaped tensors. Returns ``{"path", "tensors"}``.
    """
    p = Path(path)
    if not p.is_file():
        raise InitFromError(f"init_from={path}: no such checkpoint file")
    try:
        ckpt = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as e:  # pickle/zip errors of every kind: a truncated file, a non-checkpoint, unsafe globals
        raise InitFromError(f"init_from={path}: cannot be read as a weights-only checkpoint "
                            f"({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})") from None
    state = network_state(ckpt, p)
    own = net.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    shapes = [f"{k} {tuple(state[k].shape)} vs {tuple(own[k].shape)}" for k in sorted(set(own) & set(state))
              if state[k].shape != own[k].shape]
    if missing or unexpected or shapes:
        parts = []
        for what, items in (("missing", missing), ("unexpected", unexpected), ("shape mismatch (checkpoint vs "
                                                                               "network)", shapes)):
            if items:
                more = f" and {len(items) - 5} more" if len(items) > 5 else ""
                parts.append(f"{len(items)} {what}: {', '.join(items[:5])}{more}")
        raise InitFromError(f"init_from={path}: the checkpoint does not fit this network{_trained_with(ckpt)}; "
                            + "; ".join(parts))
    net.load_state_dict(state, strict=True)
    log.info("init_from: %d tensors from %s (optimizer and schedule start fresh)", len(state), p)
    return {"path": str(p), "tensors": len(state)}


def apply_init_from(cfg: Any, net: torch.nn.Module, resuming: bool) -> dict[str, Any] | None:
    """What ``train()`` does with ``cfg.init_from``: load it unless the run resumes from ``ckpt_path`` (which
    restores the weights it trained itself). Warns when ``experiment=finetune`` runs without it."""
    path = getattr(cfg, "init_from", None)
    if path is None:
        if getattr(cfg, "experiment_name", None) == "finetune":
            log.warning("experiment=finetune without init_from=PATH: the network starts from random weights")
        return None
    if resuming:
        log.info("init_from=%s ignored: resuming from ckpt_path restores the run's own weights", path)
        return None
    return load_init_weights(net, path)
