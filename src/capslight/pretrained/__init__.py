"""Network weights on disk: training checkpoints (:func:`load_checkpoint_net`) and the CAPS weights that ship with
the package, what ``CAPS()`` uses when no checkpoint is given (:func:`load_pretrained`).

The file (``capslight/pretrained/caps.pt``) is weights-only: a plain dict that ``torch.load(weights_only=True)``
reads without running any pickle::

    {"format": "capslight-weights", "version": 1,
     "model": {...},            # the network's model config (plain containers), as in a training checkpoint
     "state_dict": {...},       # CAPSNet weights, floating tensors stored as float16, the rest as they are
     "sha256": "...",           # digest of the state dict (names, dtypes, shapes, bytes): a flipped byte is caught
     "provenance": {...}}       # how it was trained: recipe, data, steps, commit, CPU, evaluation

It is made from a training checkpoint by :func:`export_weights` (``make weights CKPT=...``). Float16 halves the
file; the network runs in float32 after loading (the weights are cast back on ``load_state_dict``).

A fine-tuned checkpoint can be blended with the weights it started from before it is written
(:func:`blend_states`, ``make weights CKPT=... BLEND=alpha``): every floating tensor becomes
``alpha * fine-tuned + (1 - alpha) * base``, the weight-space ensembling of WiSE-FT (Wortsman et al., CVPR 2022),
which keeps much of what the base did well that fine-tuning loses, at no cost at test time.
"""

from __future__ import annotations

import hashlib
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from capslight.cli_args import REQUIRED, option, parse_command

__all__ = ["DEFAULT_WEIGHTS", "FORMAT", "SHIPPED_NAME", "PretrainedWeightsError", "blend_states", "export_weights",
           "load_checkpoint_net", "load_pretrained", "read_checkpoint", "read_weights", "check_weights",
           "run_init_weights", "state_digest", "weights_path"]

FORMAT = "capslight-weights"
VERSION = 1
DEFAULT_WEIGHTS = Path(__file__).with_name("caps.pt")
SHIPPED_NAME = "pretrained"  # the name of DEFAULT_WEIGHTS wherever a weights path is asked for (init_from=pretrained)


def weights_path(spec: str | Path) -> Path:
    """The file a weights argument names: :data:`DEFAULT_WEIGHTS` for :data:`SHIPPED_NAME`, else the path itself."""
    return DEFAULT_WEIGHTS if str(spec) == SHIPPED_NAME else Path(spec)


class PretrainedWeightsError(ValueError):
    """A weights file is missing, unreadable, corrupt (digest mismatch) or not a capslight weights file."""


def state_digest(state: dict[str, torch.Tensor]) -> str:
    """sha256 over every tensor's name, dtype, shape and bytes, in name order (independent of the file's zip)."""
    h = hashlib.sha256()
    for k in sorted(state):
        t = state[k].detach().cpu().contiguous().reshape(-1)
        h.update(json.dumps([k, str(t.dtype), list(state[k].shape)]).encode())
        h.update(t.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def read_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict:
    """A capslight Lightning checkpoint as a dict, read with ``weights_only=True`` (no arbitrary pickles);
    ``ValueError`` naming the file when it is missing or unreadable."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"checkpoint file not found: {path}")
    try:
        return torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:  # a corrupt file or a pickle that needs arbitrary classes
        raise ValueError(f"cannot read checkpoint {path} with weights_only=True: {e}") from e


def load_checkpoint_net(path: str | Path, map_location: str | torch.device = "cpu"):
    """Rebuild the ``CAPSNet`` of a capslight Lightning checkpoint (:func:`read_checkpoint`).

    The layout (docs/contracts.md): ``state_dict`` keys ``net.*`` and ``hyper_parameters["cfg"]["model"]``.
    """
    path = Path(path)
    ckpt = read_checkpoint(path, map_location)
    if isinstance(ckpt, dict) and ckpt.get("format") == FORMAT:  # a weights file, checked by its own reader
        net, model_cfg, _ = load_pretrained(path)
        return net, model_cfg
    try:
        model_cfg = ckpt["hyper_parameters"]["cfg"]["model"]
        state = ckpt["state_dict"]
    except (KeyError, TypeError):
        raise ValueError(
            f"{path}: not a capslight checkpoint (needs state_dict and hyper_parameters.cfg.model)") from None
    net_state = {k[len("net."):]: v for k, v in state.items() if k.startswith("net.")}
    if not net_state:
        raise ValueError(f"{path}: state_dict has no 'net.*' keys")
    try:
        net, model_cfg = _build_net(model_cfg, net_state)
    except ValueError as e:  # e.g. a state dict of another backbone or other feature dims than the config says
        raise ValueError(f"{path}: its weights do not fit the network its model config describes "
                         f"(backbone {model_cfg.get('backbone', {}).get('name')!r}): {e}") from e
    return net, model_cfg


def blend_states(finetuned: dict[str, torch.Tensor], base: dict[str, torch.Tensor],
                 alpha: float) -> dict[str, torch.Tensor]:
    """``alpha * finetuned + (1 - alpha) * base`` for every floating tensor (in float32, returned in
    ``finetuned``'s dtype); the others (BatchNorm's ``num_batches_tracked``) are ``finetuned``'s.

    ``alpha`` in [0, 1]: 1 is the fine-tuned network, 0 the base. ``ValueError`` naming the first mismatch when the
    two are not the same network (names, shapes, dtypes kinds).
    """
    if not 0.0 <= alpha <= 1.0:
        raise ValueError(f"blend alpha must be in [0, 1], got {alpha}")
    if finetuned.keys() != base.keys():
        diff = sorted(set(finetuned) ^ set(base))
        raise ValueError(f"the two networks differ in their tensors: {', '.join(diff[:3])}"
                         f"{' ...' if len(diff) > 3 else ''}")
    out = {}
    for k, a in finetuned.items():
        b = base[k]
        if a.shape != b.shape or a.is_floating_point() != b.is_floating_point():
            raise ValueError(f"{k}: {tuple(a.shape)} {a.dtype} against the base's {tuple(b.shape)} {b.dtype}")
        out[k] = ((alpha * a.float() + (1.0 - alpha) * b.float()).to(a.dtype) if a.is_floating_point()
                  else a.clone())
    return out


def run_init_weights(ckpt: str | Path) -> Path:
    """The weights a training run started from: its checkpoint's ``init_from`` (``pretrained``: the shipped file);
    ``ValueError`` naming the checkpoint when the run did not start from weights or that file is gone."""
    try:
        init = read_checkpoint(ckpt)["hyper_parameters"]["cfg"].get("init_from")
    except (KeyError, TypeError, AttributeError):
        raise ValueError(f"{ckpt}: not a capslight training checkpoint (no hyper_parameters.cfg)") from None
    if not init:
        raise ValueError(f"{ckpt}: the run did not start from weights (init_from is unset), so it has no base to "
                         "blend with; name one (blend_with=PATH)")
    path = weights_path(init)
    if not path.is_file():
        raise ValueError(f"{ckpt}: the run started from init_from={init}, which is not a file here ({path})")
    return path


def export_weights(ckpt: str | Path, out: str | Path, provenance: dict[str, Any] | None = None,
                   blend_with: str | Path | None = None, blend_alpha: float = 1.0) -> Path:
    """A capslight training checkpoint -> a weights-only float16 file at ``out`` (atomic write); returns ``out``.

    The checkpoint's model (``net.*``: the EMA when the run kept one) and its model config are kept; the optimizer,
    the trained (non-EMA) weights and everything else are dropped. With ``blend_with`` (a weights file or a
    checkpoint of the same network, typically the one the run started from), the written weights are
    :func:`blend_states` of the two at ``blend_alpha``, and the provenance records the base and alpha.
    """
    net, model_cfg = load_checkpoint_net(ckpt)
    state = net.state_dict()
    provenance = dict(provenance or {})
    if blend_with is not None:
        base_state = load_checkpoint_net(blend_with)[0].state_dict()
        try:
            state = blend_states(state, base_state, blend_alpha)
        except ValueError as e:
            raise ValueError(f"cannot blend {ckpt} with {blend_with}: {e}") from e
        shipped = Path(blend_with).resolve() == DEFAULT_WEIGHTS.resolve()  # named without this machine's path
        provenance["blend"] = {"base": "the shipped weights (capslight/pretrained/caps.pt)" if shipped
                               else str(blend_with), "alpha": blend_alpha,
                               "base_sha256": state_digest(_as_stored(base_state))}
    state = _as_stored(state)
    doc = {"format": FORMAT, "version": VERSION, "model": model_cfg, "state_dict": state,
           "sha256": state_digest(state), "provenance": provenance}
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    torch.save(doc, tmp)
    tmp.replace(out)
    return out


def _as_stored(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """A state dict as a weights file stores it: floating tensors in float16, the rest as they are, on the CPU."""
    return {k: (v.detach().to(torch.float16) if v.is_floating_point() else v.detach()).cpu().clone()
            for k, v in state.items()}


def read_weights(path: str | Path | None = None) -> dict[str, Any]:
    """The checked contents of a weights file (default: the shipped one); :class:`PretrainedWeightsError` naming
    the file when it is missing, unreadable, not a capslight weights file or its digest does not match."""
    path = Path(path) if path is not None else DEFAULT_WEIGHTS
    if not path.is_file():
        hint = (" (this installation has no shipped weights: reinstall capslight, or pass a checkpoint)"
                if path == DEFAULT_WEIGHTS else "")
        raise PretrainedWeightsError(f"pretrained weights not found: {path}{hint}")
    try:
        doc = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # truncated, not a torch file, or a pickle that needs arbitrary classes
        raise PretrainedWeightsError(f"cannot read pretrained weights {path}: {e}") from e
    return check_weights(doc, path)


def check_weights(doc: Any, path: str | Path) -> dict[str, Any]:
    """``doc`` (a file's ``torch.load`` result) when it is a capslight weights file of this version whose digest
    matches; :class:`PretrainedWeightsError` naming ``path`` otherwise."""
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise PretrainedWeightsError(f"{path}: not a capslight weights file (format={got!r}; a training "
                                     "checkpoint goes to CAPS.from_checkpoint)")
    if doc.get("version") != VERSION:
        raise PretrainedWeightsError(f"{path}: weights file version {doc.get('version')!r}, this capslight reads "
                                     f"version {VERSION}")
    missing = [k for k in ("model", "state_dict", "sha256") if k not in doc]
    if missing:
        raise PretrainedWeightsError(f"{path}: weights file lacks {', '.join(missing)}")
    digest = state_digest(doc["state_dict"])
    if digest != doc["sha256"]:
        raise PretrainedWeightsError(f"{path}: corrupt weights (sha256 of the state dict is {digest[:12]}..., the "
                                     f"file records {str(doc['sha256'])[:12]}...)")
    return doc


def load_pretrained(path: str | Path | None = None):
    """``(CAPSNet in float32, eval mode, its model config, provenance)`` from a weights file (default: shipped)."""
    doc = read_weights(path)
    try:
        net, model_cfg = _build_net(doc["model"], doc["state_dict"])  # load_state_dict casts into float32
    except ValueError as e:
        raise PretrainedWeightsError(f"{path or DEFAULT_WEIGHTS}: its weights do not fit the network its model "
                                     f"config describes: {e}") from e
    return net.eval(), model_cfg, dict(doc.get("provenance") or {})


def _build_net(model_cfg: dict[str, Any], state: dict[str, torch.Tensor]):
    """``(CAPSNet holding state, model_cfg with backbone.weights=None)``; ``ValueError`` when the state does not fit.

    The backbone's init weights are irrelevant (the state dict overwrites them) and may not be on disk, so the
    network is built without them."""
    from capslight.models.caps_net import CAPSNet

    model_cfg = {**model_cfg, "backbone": {**model_cfg.get("backbone", {}), "weights": None}}
    try:
        net = CAPSNet.from_config(model_cfg)
        net.load_state_dict(state)
    except (RuntimeError, ValueError, KeyError, TypeError) as e:
        raise ValueError(str(e)) from e
    return net, model_cfg


@dataclass
class WeightsArgs:
    """The shipped weights file from a capslight training checkpoint (make weights): float16 weights, the model
    config, a digest and the provenance."""

    ckpt: str = option(REQUIRED, help="a capslight training checkpoint")
    out: str = option(str(DEFAULT_WEIGHTS), help="weights file to write")
    provenance: str | None = option(None, help="a JSON file of how it was trained (recipe, data, steps, ...)")
    blend_with: str | None = option(None, help="blend with these weights before writing: a weights file or "
                                              "checkpoint, 'init' (what the run started from, its init_from) or "
                                              "'shipped' (the package's own)")
    blend_alpha: float = option(0.5, help="with blend_with: the fine-tuned share, alpha*ckpt + (1-alpha)*base")


def main(argv: list[str] | None = None) -> int:
    """``python -m capslight.pretrained ckpt=PATH [out=PATH] [provenance=JSON-FILE] [blend_with=PATH|init|shipped
    blend_alpha=A]`` (``make weights``)."""
    args, code = parse_command(WeightsArgs, sys.argv[1:] if argv is None else argv, "capslight.pretrained",
                               usage="python -m capslight.pretrained ckpt=PATH [out=PATH] [provenance=JSON-FILE] "
                                     "[blend_with=PATH|init|shipped blend_alpha=A]")
    if args is None:
        return code
    try:
        prov = json.loads(Path(args.provenance).read_text()) if args.provenance else {}
        base: str | Path | None = args.blend_with
        if base == "shipped":
            base = DEFAULT_WEIGHTS
        elif base == "init":
            base = run_init_weights(args.ckpt)
        out = export_weights(args.ckpt, args.out, prov, blend_with=base, blend_alpha=args.blend_alpha)
        read_weights(out)
    except (ValueError, OSError) as e:
        print(f"capslight.pretrained: error: {e}", file=sys.stderr)
        return 1
    print(f"wrote {out} ({out.stat().st_size / 2**20:.1f} MiB)")
    return 0
