"""Learned peers as feature methods: ``disk`` and ``aliked`` (their own keypoints and descriptors, or their
descriptors at any other detector's keypoints), and LightGlue for them, all kornia modules with the weights of the
``peers`` extra (located and loaded by :mod:`capslight.keypoints.learned`; nothing is downloaded).

Functional cores on tensors (:func:`disk_describe`, :func:`aliked_describe`, :func:`lightglue_match`,
:func:`load_lightglue`) and thin registered methods (:class:`DiskMethod`, :class:`AlikedMethod`) with the
interface of :mod:`capslight.features.methods`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from capslight.features.methods import FeatureMethod, MethodConfig, register_method
from capslight.keypoints.learned import (
    EXTRACTOR_WEIGHTS,
    aliked_features,
    cached_net,
    disk_features,
    image_tensor,
    load_into,
    load_state_dict_file,
    peer_weights_path,
    weights_identity,
)

__all__ = [
    "LIGHTGLUE_WEIGHTS",
    "load_lightglue",
    "cached_lightglue",
    "disk_describe",
    "aliked_describe",
    "lightglue_match",
    "DiskConfig",
    "DiskMethod",
    "AlikedConfig",
    "AlikedMethod",
]

LIGHTGLUE_WEIGHTS = {"disk": "disk_lightglue.pth", "aliked": "aliked_lightglue.pth"}


def load_lightglue(features: str, weights: str | Path | None = None, **conf: Any) -> torch.nn.Module:
    """kornia's LightGlue for ``features`` (``disk`` or ``aliked``) with the shipped weights; ``conf`` overrides
    LightGlue's settings (e.g. ``filter_threshold``, ``depth_confidence``, ``width_confidence``)."""
    import kornia.feature as KF

    if features not in LIGHTGLUE_WEIGHTS:
        raise ValueError(f"LightGlue features {features!r} is not one of {tuple(LIGHTGLUE_WEIGHTS)}")
    path = Path(weights) if weights is not None else peer_weights_path(LIGHTGLUE_WEIGHTS[features])
    # features=None builds the network without fetching anything; the per-feature settings (input_dim) come from
    # kornia's own table, the weights from our file.
    lg_conf = {k: v for k, v in KF.LightGlue.features[features].items() if k != "weights"}
    lg = KF.LightGlue(features=None, **{**conf, **lg_conf})
    state = load_state_dict_file(path)
    # The released checkpoints name the attention blocks as older LightGlue did (kornia renames them the same way).
    for i in range(lg.conf.n_layers):
        state = {k.replace(f"self_attn.{i}.", f"transformers.{i}.self_attn.")
                  .replace(f"cross_attn.{i}.", f"transformers.{i}.cross_attn."): v for k, v in state.items()}
    return load_into(lg, state, path)


@lru_cache(maxsize=4)
def cached_lightglue(features: str, weights: str | None, conf: tuple[tuple[str, float], ...]) -> torch.nn.Module:
    """:func:`load_lightglue` once per setting (loading takes ~0.5 s; a benchmark builds one matcher per method)."""
    return load_lightglue(features, weights, **dict(conf))


@torch.no_grad()
def disk_describe(net, image: torch.Tensor, keypoints: torch.Tensor) -> torch.Tensor:
    """DISK descriptors ``(N, 128)`` (unit L2) at any ``keypoints (N, 2)`` px of ``image (1, 3, H, W)``: the dense
    map read bilinearly (at DISK's own integer keypoints, what :func:`disk_features` returns)."""
    from capslight.geometry import sample_at_pixels

    h, w = image.shape[-2:]
    ph, pw = -h % 16, -w % 16  # the U-Net needs multiples of 16: pad bottom/right as DISK.forward does, crop back
    dense = net.heatmap_and_dense_descriptors(F.pad(image, (0, pw, 0, ph)))[1][..., :h, :w]
    desc = sample_at_pixels(dense, keypoints[None].to(dense.dtype), (h, w))[0]
    return F.normalize(desc.float(), dim=-1)


@torch.no_grad()
def aliked_describe(net, image: torch.Tensor, keypoints: torch.Tensor) -> torch.Tensor:
    """ALIKED descriptors ``(N, D)`` (unit L2, its deformable head SDDH) at any ``keypoints (N, 2)`` px inside
    ``image (1, 3, H, W)`` (at ALIKED's own keypoints, what :func:`aliked_features` returns)."""
    from capslight.geometry import check_points_inside

    h, w = image.shape[-2:]
    check_points_inside("keypoints", keypoints, (h, w))
    fmap, _ = net.extract_dense_map(image)
    # ALIKED's own normalisation (align_corners=True): pixel x in [0, W - 1] <-> [-1, 1]
    uv = 2.0 * keypoints.to(fmap.dtype) / keypoints.new_tensor([w - 1, h - 1]) - 1.0
    desc, _ = net.desc_head(fmap, [uv])
    return desc[0].float()


def _lightglue_side(f: dict, name: str, device) -> dict[str, torch.Tensor]:
    for key in ("keypoints", "descriptors", "image_hw"):
        if key not in f:
            raise ValueError(f"LightGlue needs {key!r} in the features of {name}; got keys {sorted(f)}")
    h, w = (int(v) for v in np.asarray(f["image_hw"]).reshape(2))
    kp = torch.as_tensor(np.asarray(f["keypoints"], np.float32)).reshape(1, -1, 2).to(device)
    desc = torch.as_tensor(np.asarray(f["descriptors"], np.float32)).to(device)
    if desc.ndim != 2 or desc.shape[0] != kp.shape[1]:
        raise ValueError(f"the features of {name} have {kp.shape[1]} keypoints but descriptors of shape "
                         f"{tuple(desc.shape)}")
    return {"keypoints": kp, "descriptors": desc[None],
            "image_size": torch.tensor([[w, h]], dtype=torch.float32, device=device)}


@torch.no_grad()
def lightglue_match(lg, feats0: dict, feats1: dict) -> tuple[np.ndarray, np.ndarray]:
    """LightGlue on two feature dicts (``keypoints (N, 2)`` px, ``descriptors (N, D)``, ``image_hw (2,)``).

    Returns ``indices (M, 2)`` int64 into the two keypoint lists and ``scores (M,)`` float32 match confidences in
    (0, 1], ordered by the index into image 0.
    """
    device = next(lg.parameters()).device
    d0, d1 = _lightglue_side(feats0, "image 0", device), _lightglue_side(feats1, "image 1", device)
    if d0["descriptors"].shape[-1] != d1["descriptors"].shape[-1]:
        raise ValueError(f"descriptor dimensions differ: {d0['descriptors'].shape[-1]} vs "
                         f"{d1['descriptors'].shape[-1]}")
    if d0["keypoints"].shape[1] == 0 or d1["keypoints"].shape[1] == 0:
        return np.zeros((0, 2), np.int64), np.zeros(0, np.float32)
    out = lg({"image0": d0, "image1": d1})
    idx, sc = out["matches"][0], out["scores"][0]
    order = torch.argsort(idx[:, 0])
    return idx[order].cpu().numpy().astype(np.int64), sc[order].float().cpu().numpy().astype(np.float32)


def _numpy(out: dict[str, torch.Tensor]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (out["keypoints"].cpu().numpy().astype(np.float32).reshape(-1, 2),
            out["descriptors"].cpu().numpy().astype(np.float32), out["scores"].cpu().numpy().astype(np.float32))


@dataclass
class DiskConfig(MethodConfig):
    detector: str = "disk"  # its own keypoints; any other detector: DISK descriptors at its keypoints
    weights: str | None = None  # a DISK checkpoint ({"extractor": state dict}); None: the peers extra's `depth`
    window_size: int = 5  # NMS window of its own detector
    score_threshold: float = 0.0


@register_method("disk")
class DiskMethod(FeatureMethod):
    """DISK (Tyszkiewicz et al. 2020), ``depth`` weights: keypoints and 128-D unit descriptors.

    ``lightglue`` names the LightGlue weights trained on these features (None at another detector's keypoints)."""

    Config = DiskConfig

    @property
    def net(self):
        return cached_net("disk", self.cfg.weights)

    @property
    def lightglue(self) -> str | None:
        return "disk" if self.cfg.detector == "disk" else None

    def _extract(self, image):
        if self.cfg.detector != "disk":
            return super()._extract(image)
        return _numpy(disk_features(self.net, image_tensor(image), self.cfg.max_keypoints, self.cfg.window_size,
                                    self.cfg.score_threshold))

    def _describe(self, image, xy):
        kp = torch.as_tensor(np.asarray(xy, np.float32).reshape(-1, 2))
        if kp.shape[0] == 0:
            return np.zeros((0, self.net.desc_dim), np.float32)
        return disk_describe(self.net, image_tensor(image), kp).numpy()

    def _config(self) -> dict[str, Any]:
        out = {**super()._config(), "weights": weights_identity(self.cfg.weights, EXTRACTOR_WEIGHTS["disk"])}
        if self.cfg.detector == "disk":
            out.update(window_size=self.cfg.window_size, score_threshold=self.cfg.score_threshold)
        return out


@dataclass
class AlikedConfig(MethodConfig):
    detector: str = "aliked"  # its own keypoints; any other detector: ALIKED descriptors at its keypoints
    model: str = "aliked-n16"  # aliked-n16 | aliked-n16rot | aliked-n32 | aliked-t16 (all shipped)
    weights: str | None = None  # None: the peers extra's file of `model`
    # 0: the max_keypoints strongest maxima (the budget every method gets); > 0: those above it (LightGlue's
    # own set-up uses 0.2 with no budget)
    detection_threshold: float = 0.0


@register_method("aliked")
class AlikedMethod(FeatureMethod):
    """ALIKED (Zhao et al. 2023): sub-pixel keypoints and unit descriptors (128-D for n16/n32, 64-D for t16)."""

    Config = AlikedConfig

    @property
    def net(self):
        return cached_net("aliked", self.cfg.model, self.cfg.weights)

    @property
    def lightglue(self) -> str | None:
        # LightGlue's ALIKED weights were trained on aliked-n16 features
        return "aliked" if self.cfg.detector == "aliked" and self.cfg.model == "aliked-n16" else None

    def _extract(self, image):
        if self.cfg.detector != "aliked":
            return super()._extract(image)
        return _numpy(aliked_features(self.net, image_tensor(image), self.cfg.max_keypoints,
                                      self.cfg.detection_threshold))

    def _describe(self, image, xy):
        kp = torch.as_tensor(np.asarray(xy, np.float32).reshape(-1, 2))
        if kp.shape[0] == 0:
            return np.zeros((0, self.net.desc_head.agg_weights.shape[-1]), np.float32)
        return aliked_describe(self.net, image_tensor(image), kp).numpy()

    def _config(self) -> dict[str, Any]:
        out = {**super()._config(), "model": self.cfg.model,
               "weights": weights_identity(self.cfg.weights, EXTRACTOR_WEIGHTS[self.cfg.model])}
        if self.cfg.detector == "aliked":
            out["detection_threshold"] = self.cfg.detection_threshold
        return out
