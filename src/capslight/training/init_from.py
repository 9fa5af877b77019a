"""``init_from=PATH``: start a run from the network weights of a checkpoint (fine-tuning), nothing else.

Unlike ``ckpt_path`` (resume: weights, optimizer, scheduler, step counter, data order), ``init_from`` copies only the
network's tensors (parameters and BatchNorm statistics), read with ``torch.load(weights_only=True)`` so a checkpoint
from elsewhere cannot run code; the optimizer, the learning-rate schedule and the step counter start fresh.

The network is the checkpoint's, not only its tensors: the same tensors compute another function under another
``model`` config (``coarse_stride=8`` dilates layer3 with the weights of stride 16, ``input_norm`` changes what
layer1 reads), so a fine-tune from ``experiment=finetune``'s schema defaults would silently train, and save, another
network. :func:`adopt_checkpoint_model` therefore takes the checkpoint's ``model`` section, names every key where
that overrode the run's config, and keeps the run's value only for the keys ``init_model_from_run`` lists and for
:data:`RUN_MODEL_KEYS` (how it runs, not what it computes).
"""

from __future__ import annotations

import logging
import re
from pathlib import Path
from typing import Any

import torch

__all__ = ["InitFromError", "RUN_MODEL_KEYS", "read_init_checkpoint", "as_data", "adopt_checkpoint_model",
           "load_init_weights", "network_state", "apply_init_from"]

log = logging.getLogger(__name__)

# ``model`` keys that say how this run computes, not what: the run's value stands whatever the checkpoint says. The
# ImageNet initialisation is replaced by the checkpoint's tensors anyway (and its file may not exist here); the
# memory format and the fine window's implementation give the same function.
RUN_MODEL_KEYS = ("backbone.weights", "channels_last", "matching.window_impl", "matching.window_dense_max_elems")
_INTERPOLATION_START = re.compile(r"(\\*)\$\{")  # the backslashes before a "${" and the "${"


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




def read_init_checkpoint(path: str | Path) -> Any:
    """The ``init_from`` file, read weights-only; :class:`InitFromError` naming it when missing or unreadable.

    A capslight weights file (:mod:`capslight.pretrained`, ``init_from=pretrained`` for the shipped one) is checked
    by its own reader and returned in a Lightning checkpoint's layout (``net.*`` tensors, the stored model config).
    """
    from capslight.pretrained import FORMAT, PretrainedWeightsError, check_weights, weights_path

    p = weights_path(path)  # init_from=pretrained: the weights that ship with the package
    if not p.is_file():
        raise InitFromError(f"init_from={path}: no such checkpoint file" + (f" ({p})" if p != Path(path) else ""))
    try:
        ckpt = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as e:  # pickle/zip errors of every kind: a truncated file, a non-checkpoint, unsafe globals
        raise InitFromError(f"init_from={path}: cannot be read as a weights-only checkpoint "
                            f"({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})") from None
    if isinstance(ckpt, dict) and ckpt.get("format") == FORMAT:
        try:
            doc = check_weights(ckpt, p)
        except PretrainedWeightsError as e:
            raise InitFromError(f"init_from={path}: {e}") from None
        return {"state_dict": {f"net.{k}": v.float() if v.is_floating_point() else v
                               for k, v in doc["state_dict"].items()},
                "hyper_parameters": {"cfg": {"model": doc["model"]}}}
    return ckpt


def as_data(node: Any) -> Any:
    r"""``node`` (plain containers, e.g. a checkpoint's stored config) with every ``${`` of its strings escaped, so
    that OmegaConf reads each string as itself: a stored config is data, and resolving it would run its resolvers
    (``${oc.env:VAR}`` puts an environment variable's value into this run's config, results and log).

    A run saves its config resolved, so a stored string holds an interpolation only when someone wrote one in. The
    escape doubles the backslashes before ``${`` and adds one (OmegaConf's rule: ``\\${`` is a backslash then an
    interpolation, ``\${`` a literal ``${``)."""
    if isinstance(node, dict):
        return {k: as_data(v) for k, v in node.items()}
    if isinstance(node, list | tuple):
        return [as_data(v) for v in node]
    if isinstance(node, str):
        return _INTERPOLATION_START.sub(lambda m: m.group(1) * 2 + "\\${", node)
    return node


def adopt_checkpoint_model(cfg: Any, ckpt: Any, path: str | Path) -> list[str]:
    """Set ``cfg.model`` (in place) to the ``init_from`` checkpoint's model, so that the run trains the network
    the tensors belong to. Returns ``"model.KEY: run -> checkpoint"`` for each key it changed (also logged as a
    warning).

    A key the checkpoint lacks (a config from before the key existed) is the schema's default, the behaviour
    before it; the keys of ``cfg.init_model_from_run`` and :data:`RUN_MODEL_KEYS` keep the run's value. A bare
    state dict carries no config: the run's ``model`` stands. A key of the checkpoint's model that this version's
    schema does not have, or an ``init_model_from_run`` entry that names no model key, is an
    :class:`InitFromError` naming it.
    """
    from omegaconf import OmegaConf

    from capslight.config import ModelConfig
    from capslight.training.resume import flatten_keys, key_covered

    flat_run = flatten_keys(OmegaConf.to_container(cfg.model, resolve=True))
    keep = [str(k) for k in (cfg.get("init_model_from_run") or [])]
    for k in keep:
        bare = k[len("model."):] if k.startswith("model.") else None
        if bare is None or not any(key_covered(f, [bare]) for f in flat_run):
            raise InitFromError(f"init_model_from_run: {k!r} is not a key of the model config (model.<key>, e.g. "
                                "model.input_norm)")
    try:
        stored = ckpt["hyper_parameters"]["cfg"]["model"]
    except (KeyError, TypeError):
        log.info("init_from=%s has no stored model config (a bare state dict): the run's model config stands", path)
        return []
    try:
        adopted = OmegaConf.merge(OmegaConf.structured(ModelConfig), as_data(stored))
        # a stored string in a typed field (an int, a float) fails its type here, where it is read
        flat = flatten_keys(OmegaConf.to_container(adopted, resolve=True))
    except Exception as e:  # omegaconf's ConfigKeyError / ValidationError: the message names the key
        lines = str(e).splitlines()
        where = next((ln.strip() for ln in lines if ln.strip().startswith("full_key:")), "")
        raise InitFromError(f"init_from={path}: its model config does not fit this version's schema "
                            f"({type(e).__name__}: {lines[0] if lines else ''}{'; ' + where if where else ''})"
                            ) from None
    run_wins = (*RUN_MODEL_KEYS, *(k[len("model."):] for k in keep))
    changed = []
    for k, v in sorted(flat.items()):
        if key_covered(k, run_wins):
            OmegaConf.update(adopted, k, flat_run[k])
        elif v != flat_run.get(k):
            changed.append(f"model.{k}: {flat_run.get(k)!r} -> {v!r}")
    cfg.model = adopted
    if changed:
        log.warning("init_from=%s: the network is the checkpoint's; %d model key(s) taken from it over this run's "
                    "config (keep the run's with init_model_from_run=[KEY,...]):\n  %s", path, len(changed),
                    "\n  ".join(changed))
    return changed


def load_init_weights(net: torch.nn.Module, path: str | Path, ckpt: Any = None) -> dict[str, Any]:
    """Copy the network weights of checkpoint ``path`` into ``net`` (strict: every tensor, every shape).

    Raises :class:`InitFromError` naming the file for a missing or unreadable file and, for a checkpoint of another
    architecture, the missing, unexpected and mis-shaped tensors. ``ckpt``: the file already read
    (:func:`read_init_checkpoint`). Returns ``{"path", "tensors"}``.
    """
    p = Path(path)
    ckpt = read_init_checkpoint(p) if ckpt is None else ckpt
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


def apply_init_from(cfg: Any, net: torch.nn.Module, resuming: bool, ckpt: Any = None) -> dict[str, Any] | None:
    """What ``train()`` does with ``cfg.init_from`` once the network is built (from the model config
    :func:`adopt_checkpoint_model` set): load its weights unless the run resumes from ``ckpt_path`` (which restores
    the weights it trained itself). Warns when ``experiment=finetune`` runs without it."""
    path = getattr(cfg, "init_from", None)
    if path is None:
        if getattr(cfg, "experiment_name", None) == "finetune":
            log.warning("experiment=finetune without init_from=PATH: the network starts from random weights")
        return None
    if resuming:
        log.info("init_from=%s ignored: resuming from ckpt_path restores the run's own weights", path)
        return None
    return load_init_weights(net, path, ckpt=ckpt)
