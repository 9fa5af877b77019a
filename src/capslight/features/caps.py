"""Inference API: ``CAPS().extract(image, keypoints="sift")`` (the shipped weights; ``CAPS.from_checkpoint(path)``
for your own) and ``match_pair``.

Descriptors are the paper's hierarchical descriptors (Sec. 3.4, "Matching at Test Time"): coarse and fine
features bilinearly interpolated at the keypoints, each L2-normalised and concatenated (``CAPSNet.describe``;
256-d for the default 128 + 128 and unit norm overall), matched by Euclidean distance.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from capslight.descriptor_layout import check_coarse_weight, check_descriptor_scales, descriptor_levels
from capslight.features.frames import FRAME_DESCRIPTORS, match_best_frame
from capslight.features.nearest_neighbours import Matches, mutual_nn_match
from capslight.features.steering import (
    RECOMMENDED_STEERING,
    STEERABLE_DETECTORS,
    SteeringFrames,
    extract_steered,
    steering_frames,
)
from capslight.image import normalize, resize_longer_side, scale_points, to_tensor
from capslight.keypoints import DETECTORS, detect_keypoints, grid_points
from capslight.pretrained import load_checkpoint_net, read_checkpoint  # re-exported: the API reads them here

__all__ = ["CAPS", "DenseMaps", "match_pair", "load_checkpoint_net", "read_checkpoint"]


def _to_input(image: np.ndarray | torch.Tensor) -> tuple[torch.Tensor, np.ndarray | None]:
    """One image -> ``(3, H, W)`` ImageNet-normalised float32, plus the uint8 RGB array when one was given.

    uint8 ``(H, W, 3)`` RGB numpy, or a float tensor ``(3, H, W)`` in [0, 1] (not yet normalised)."""
    if isinstance(image, np.ndarray):
        if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
            raise ValueError(f"image must be uint8 (H, W, 3) RGB; got {image.dtype} {image.shape}")
        return normalize(to_tensor(image)), image
    if isinstance(image, torch.Tensor):
        if image.ndim != 3 or image.shape[0] != 3 or not image.is_floating_point():
            raise ValueError(f"image tensor must be float (3, H, W) in [0, 1]; got {image.dtype} "
                             f"{tuple(image.shape)}")
        if image.min() < -1e-3 or image.max() > 1 + 1e-3:
            raise ValueError("image tensor values must be in [0, 1] (normalisation happens inside)")
        u8 = (image.detach().clamp(0, 1) * 255).round().byte().permute(1, 2, 0).cpu().numpy()
        return normalize(image.float().cpu()), u8
    raise ValueError(f"image must be a numpy array or a torch tensor; got {type(image).__name__}")


@dataclass
class DenseMaps:
    """One image's dense maps as the network saw it (:meth:`CAPS.dense_maps`).

    Attributes:
        feats: ``{"coarse": (1, Cc, hc, wc), "fine": (1, Cf, h4, w4)}`` (:meth:`CAPSNet.features`).
        hw: ``(H', W')`` of the network's input (the image after ``resize``).
        scale: ``(sx, sy) = (W' / W, H' / H)``: the given image's pixels map to the input's by
            :func:`~capslight.image.scale_points`.
        image_hw: ``(H, W)`` of the given image.
    """

    feats: dict[str, torch.Tensor]
    hw: tuple[int, int]
    scale: tuple[float, float]
    image_hw: tuple[int, int]


class CAPS:
    """Dense CAPS descriptors at keypoints.

    Args:
        net: a ``CAPSNet`` (``features(image)``, ``describe(feats, xy, image_hw)``); ``None`` (default): the weights
            that ship with the package (:mod:`capslight.pretrained`).
        device: ``"cpu"``, ``"cuda"``, ... (default: CUDA when available).
        max_keypoints: the detector's default keypoint budget.
        superpoint_weights: a local SuperPoint state-dict file, for ``keypoints="superpoint"``.
        levels: which levels make the descriptor: ``None`` (coarse and fine, the paper's), ``("coarse",)`` or
            ``("fine",)``.
        resize: preprocessing (LightGlue / glue-factory style): the longer image side in pixels that the network
            and the detector see (:func:`capslight.image.resize_longer_side`); keypoints go in and come out in the
            coordinates of the given image. ``None`` (default): the native size.
        coarse_weight: the coarse level's weight in the coarse || fine descriptor (``CAPSNet.describe``); ``None``
            (default): the network's own ``descriptor_coarse_weight`` (from its checkpoint's model config).
        scales: the descriptor pyramid: each image (after ``resize``) goes through the network at each of these
            scales (bilinear, ``align_corners=False``: pixel ``x`` maps to ``(x + 0.5) s - 0.5``), and each
            keypoint's descriptors are fused level by level (``CAPSNet.fuse_scales``); keypoints are detected once,
            at scale 1. ``None`` (default): the network's own ``descriptor_scales`` (``(1.0,)``, the paper's one
            pass, unless its checkpoint's model config says otherwise).
        steer: keypoint-frame steering (:mod:`capslight.features.steering`; not the paper's): each keypoint of
            ``keypoints="sift"`` or ``"orb"`` described in the image turned by its orientation and resized toward a
            canonical size. ``True``: the grid of ``make eval-real STEER=1``
            (:data:`~capslight.features.steering.RECOMMENDED_STEERING`; 56 forward passes an image), or a
            :class:`~capslight.features.steering.SteeringFrames`. ``False`` (default): off, one pass.
        steer_keep_upright: with ``steer``, the upright descriptor beside the steered one, ``(N, 2 D)`` (default;
            ``make eval-real STEER=1``'s): it keeps the "up" of a gravity-aligned photo.
    """

    def __init__(self, net: torch.nn.Module | None = None, device: str | torch.device | None = None,
                 max_keypoints: int = 2048, superpoint_weights: str | None = None,
                 levels: tuple[str, ...] | list[str] | None = None, resize: int | None = None,
                 coarse_weight: float | None = None, scales: tuple[float, ...] | list[float] | None = None,
                 steer: bool | SteeringFrames = False, steer_keep_upright: bool = True):
        self.model_cfg: dict[str, Any] | None = None
        if net is None:
            from capslight.pretrained import load_pretrained

            net, self.model_cfg, _ = load_pretrained()
        self.device = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
        self.net = net.to(self.device).eval()
        self.max_keypoints = max_keypoints
        self.superpoint_weights = superpoint_weights
        self.levels = None if levels is None else descriptor_levels(levels)
        self.resize = resize
        resize_longer_side(np.zeros((1, 1), np.uint8), resize)  # reject a bad size here, not at the first image
        if coarse_weight is not None:
            check_coarse_weight("coarse_weight", coarse_weight)
        self.coarse_weight = None if coarse_weight is None else float(coarse_weight)
        self.scales = None if scales is None else check_descriptor_scales("scales", scales)
        if isinstance(steer, SteeringFrames):
            self.steering: SteeringFrames | None = steer
        elif steer is True:
            self.steering = steering_frames(**RECOMMENDED_STEERING, key="CAPS")
        elif steer is False or steer is None:
            self.steering = None
        else:
            raise ValueError(f"steer={steer!r}: True, False or a SteeringFrames (capslight.features.steering)")
        if self.steering is not None and steer_keep_upright and len(self.steering.angles) < 2:
            raise ValueError("steer_keep_upright=True needs steering with turns (rotation_bins > 1); pass "
                             "steer_keep_upright=False")
        self.steer_keep_upright = bool(steer_keep_upright)

    @classmethod
    def from_checkpoint(cls, path: str | Path, device: str | torch.device | None = None, **kwargs) -> CAPS:
        """From a capslight training checkpoint (``.ckpt``) or a weights file (:mod:`capslight.pretrained`)."""
        net, model_cfg = load_checkpoint_net(path)
        caps = cls(net, device=device, **kwargs)
        caps.model_cfg = model_cfg
        return caps

    def _keypoints(self, u8: np.ndarray | None, hw: tuple[int, int], keypoints, max_keypoints, sp_weights=None):
        if keypoints is None:
            # no detector: the dense fine grid (centres of the stride-4 cells)
            return grid_points(hw, 4), None
        if isinstance(keypoints, str):
            if keypoints not in DETECTORS:
                raise ValueError(f"keypoints={keypoints!r}: not a detector name {DETECTORS}")
            return detect_keypoints(u8, keypoints, max_keypoints, weights=sp_weights or self.superpoint_weights)
        return self._given(keypoints), None

    @staticmethod
    def _given(keypoints) -> np.ndarray:
        xy = np.asarray(keypoints.detach().cpu() if isinstance(keypoints, torch.Tensor) else keypoints,
                        np.float32)
        if xy.ndim != 2 or xy.shape[1] != 2:
            raise ValueError(f"keypoints must be (N, 2); got shape {xy.shape}")
        return xy

    @torch.no_grad()
    def extract(self, image, keypoints=None, *, max_keypoints: int | None = None, return_dense: bool = False,
                chunk: int = 8192, superpoint_weights: str | None = None,
                levels: tuple[str, ...] | list[str] | None = None, return_scales: bool = False):
        """Descriptors of one image or a list of images.

        Args:
            image: uint8 ``(H, W, 3)`` RGB, float ``(3, H, W)`` tensor in [0, 1], or a list of those (batched in
                one forward pass when all share a size). Any size: the network pads internally.
            keypoints: ``None`` (the dense stride-4 grid), a detector name (``"sift"``, ``"orb"``, ...), or an
                ``(N, 2)`` array of pixel coordinates; for a list of images, one entry per image.
            superpoint_weights: SuperPoint weights file for ``keypoints="superpoint"`` (default: the one given at
                construction).
            return_dense: also return the dense maps ``{"coarse": (Cc, h, w), "fine": (Cf, h', w')}`` (of scale 1).
            levels: overrides the constructor's ``levels`` for this call.
            return_scales: also return ``descriptors_by_scale``: ``{scale: (N, D)}``, each scale's own descriptors
                before the fusion (at no extra cost: the one pass of a pyramid that contains 1, for instance).

        Returns:
            A dict (or a list of dicts): ``keypoints (N, 2)`` f32 pixels of the input image, ``descriptors
            (N, D)`` f32 unit-norm, ``scores (N,)`` f32 (detector response; 1 for given points), ``image_hw``.
        """
        if self.steering is not None:
            return self._extract_steered(image, keypoints, max_keypoints, levels, return_dense, return_scales)
        batched = isinstance(image, (list, tuple))
        images = list(image) if batched else [image]
        if batched and keypoints is not None and not isinstance(keypoints, str):
            if len(keypoints) != len(images):
                raise ValueError(f"{len(images)} images but {len(keypoints)} keypoint arrays")
            kp_list = list(keypoints)
        else:
            kp_list = [keypoints] * len(images)
        inputs = [_to_input(im) for im in images]
        scales = [(1.0, 1.0)] * len(images)
        if self.resize is not None:  # resize the uint8 image, keep the keypoints' frame the caller's
            for i, (_, u8) in enumerate(inputs):
                small, scales[i] = resize_longer_side(u8, self.resize)
                inputs[i] = (normalize(to_tensor(small)), small)
                if kp_list[i] is not None and not isinstance(kp_list[i], str):
                    kp_list[i] = scale_points(self._given(kp_list[i]), scales[i])
        max_kp = max_keypoints or self.max_keypoints
        levels = self.levels if levels is None else descriptor_levels(levels)
        # group same-size images into one forward pass
        by_size: dict[tuple[int, int], list[int]] = {}
        for i, (t, _) in enumerate(inputs):
            by_size.setdefault(tuple(t.shape[-2:]), []).append(i)
        outs: dict[int, dict] = {}
        pyramid = self.descriptor_scales
        for hw, idx in by_size.items():
            batch = torch.stack([inputs[i][0] for i in idx]).to(self.device)
            # scale 1's maps only where they are used: a pyramid with 1, or the dense maps asked for
            feats = self.net.features(batch) if (1.0 in pyramid or return_dense) else None
            # each scale of the pyramid: (scale, the input's (sx, sy), its size, its maps); scale 1 is `feats`
            levels_of = []
            for f in pyramid:
                if f == 1.0:
                    levels_of.append((f, (1.0, 1.0), hw, feats))
                    continue
                size = (max(1, round(hw[0] * f)), max(1, round(hw[1] * f)))
                scaled = torch.nn.functional.interpolate(batch, size=size, mode="bilinear", align_corners=False,
                                                         antialias=f < 1)
                levels_of.append((f, (size[1] / hw[1], size[0] / hw[0]), size, self.net.features(scaled)))
            for b, i in enumerate(idx):
                xy, scores = self._keypoints(inputs[i][1], hw, kp_list[i], max_kp, superpoint_weights)
                # this image's maps at each scale, sliced once (not once per chunk of keypoints)
                mine = [(f, sc, size, {k: v[b : b + 1] for k, v in maps.items()}) for f, sc, size, maps in levels_of]
                desc, by_scale = [], {f: [] for f in pyramid}
                for s in range(0, len(xy), chunk):
                    part = np.ascontiguousarray(xy[s : s + chunk])
                    per_scale = []
                    for f, sc, size, maps in mine:
                        at = torch.from_numpy(scale_points(part, sc)).to(self.device)[None]
                        per_scale.append(self.net.describe(maps, at, size, levels, self.coarse_weight)[0])
                        if return_scales:
                            by_scale[f].append(per_scale[-1].float().cpu())
                    desc.append(self.net.fuse_scales(per_scale, levels, self.coarse_weight).float().cpu())
                empty = np.zeros((0, self._dim(mine[0][3], levels)), np.float32)
                d = torch.cat(desc).numpy() if desc else empty
                inv = (1.0 / scales[i][0], 1.0 / scales[i][1])
                out = {"keypoints": scale_points(xy, inv), "descriptors": d.astype(np.float32),
                       "scores": (np.ones(len(xy), np.float32) if scores is None else scores.astype(np.float32)),
                       "image_hw": np.array(images[i].shape[:2] if isinstance(images[i], np.ndarray)
                                            else images[i].shape[-2:], np.int64)}
                if return_dense:
                    out["dense"] = {k: v[b].float().cpu() for k, v in feats.items()}
                if return_scales:
                    out["descriptors_by_scale"] = {f: torch.cat(v).numpy() if v else empty for f, v in by_scale.items()}
                outs[i] = out
        results = [outs[i] for i in range(len(images))]
        return results if batched else results[0]

    def _extract_steered(self, image, keypoints, max_keypoints, levels, return_dense, return_scales):
        """:meth:`extract` with ``steer``: each image (or list of them) at ``resize``, its ``keypoints`` detector's
        keypoints described steered (:func:`capslight.features.steering.extract_steered`), one image at a time."""
        if not isinstance(keypoints, str):
            raise ValueError(f"CAPS(steer=...) describes its detector's keypoints by their orientations and sizes: "
                             f"keypoints must be a detector name, one of {STEERABLE_DETECTORS}; got "
                             f"{'an array' if keypoints is not None else None}")
        if return_dense or return_scales:
            raise ValueError("CAPS(steer=...): return_dense / return_scales are not available steered (each "
                             "keypoint blends several frames); use an extractor without steer")
        plain = copy.copy(self)  # the same network at the frames' own size, unsteered
        plain.resize, plain.steering = None, None
        batched = isinstance(image, (list, tuple))
        results = []
        for im in (list(image) if batched else [image]):
            u8 = _to_input(im)[1]
            small, s = resize_longer_side(u8, self.resize)
            xy, desc, responses, _ = extract_steered(
                small, keypoints, max_keypoints or self.max_keypoints, self.steering,
                lambda frame, pts: plain.extract(frame, keypoints=pts, levels=levels)["descriptors"],
                self.steer_keep_upright)
            results.append({"keypoints": scale_points(xy, (1.0 / s[0], 1.0 / s[1])),
                            "descriptors": desc.astype(np.float32), "scores": responses.astype(np.float32),
                            "image_hw": np.array(u8.shape[:2], np.int64)})
        return results if batched else results[0]

    @torch.no_grad()
    def dense_maps(self, image) -> DenseMaps:
        """The network's maps of one image (uint8 ``(H, W, 3)`` RGB or a float ``(3, H, W)`` tensor in [0, 1]),
        after this extractor's ``resize``."""
        t, u8 = _to_input(image)
        given_hw = tuple(int(v) for v in t.shape[-2:])
        scale = (1.0, 1.0)
        if self.resize is not None:
            small, scale = resize_longer_side(u8, self.resize)
            t = normalize(to_tensor(small))
        feats = self.net.features(t[None].to(self.device))
        return DenseMaps(feats, tuple(int(v) for v in t.shape[-2:]), scale, given_hw)

    @torch.no_grad()
    def soft_match(self, maps0: DenseMaps, maps1: DenseMaps, xy0, chunk: int = 1024,
                   temperature_factor: float = 1.0) -> dict[str, np.ndarray]:
        """The network's coarse-to-fine soft matches of points ``xy0 (N, 2)`` of image 0 (its given pixels) in
        image 1 (:meth:`CAPSNet.soft_match_features`, ``chunk`` queries at a time), at the network's softmax
        temperature times ``temperature_factor`` (< 1 sharpens the distributions).

        Returns ``xy1 (N, 2)`` f32, the expected match in image 1's given pixels (anywhere in its maps' extent,
        which the backbone's padding can take past the image's border), ``sigma (N,)`` f32, the fine distribution's
        uncertainty, the square root of its total variance (the paper's sigma, whatever the network's ``std_mode``),
        in image 1's given pixels (the network's pixels times the mean of ``1 / sx``, ``1 / sy``), and ``inside
        (N,)`` bool, ``xy1`` within image 1 (``[-0.5, W - 0.5] x [-0.5, H - 0.5]``).
        """
        if chunk < 1:
            raise ValueError(f"chunk={chunk} must be >= 1")
        if not temperature_factor > 0:
            raise ValueError(f"temperature_factor={temperature_factor} must be > 0")
        temperature = None if temperature_factor == 1.0 else self.net.matcher.temperature * temperature_factor
        pts = scale_points(self._given(xy0), maps0.scale)
        xy1 = np.zeros((len(pts), 2), np.float32)
        std = np.zeros(len(pts), np.float32)
        for s in range(0, len(pts), chunk):
            q = torch.from_numpy(np.ascontiguousarray(pts[s : s + chunk])).to(self.device)[None]
            out = self.net.soft_match_features(maps0.feats, maps1.feats, q, temperature)
            xy1[s : s + chunk] = out["xy1"][0].float().cpu().numpy()
            std[s : s + chunk] = out["var1"][0].float().clamp_min(0).sqrt().cpu().numpy()
        sx, sy = maps1.scale
        xy1 = scale_points(xy1, (1.0 / sx, 1.0 / sy))
        sigma = (std * np.float32((1.0 / sx + 1.0 / sy) / 2.0)).astype(np.float32)
        h, w = maps1.image_hw
        inside = (xy1[:, 0] >= -0.5) & (xy1[:, 0] <= w - 0.5) & (xy1[:, 1] >= -0.5) & (xy1[:, 1] <= h - 0.5)
        return {"xy1": xy1, "sigma": sigma, "inside": inside}

    @property
    def descriptor_scales(self) -> tuple[float, ...]:
        """The input scales this extractor describes at: its ``scales``, else the network's ``descriptor_scales``."""
        return self.scales if self.scales is not None else tuple(getattr(self.net, "descriptor_scales", (1.0,)))

    def with_coarse_weight(self, coarse_weight: float, key: str = "coarse_weight") -> CAPS:
        """This extractor (the same network, not a copy of it) with another coarse weight; ``self`` is unchanged.
        ``ValueError`` naming ``key`` for a weight that is not a finite number > 0."""
        check_coarse_weight(key, coarse_weight)
        other = copy.copy(self)
        other.coarse_weight = float(coarse_weight)
        return other

    def with_scales(self, scales: tuple[float, ...] | list[float], key: str = "scales") -> CAPS:
        """This extractor (the same network, not a copy of it) with another descriptor pyramid; ``self`` is
        unchanged. ``ValueError`` naming ``key`` for scales that are not distinct finite numbers > 0."""
        other = copy.copy(self)
        other.scales = check_descriptor_scales(key, scales)
        return other

    @property
    def descriptor_coarse_weight(self) -> float:
        """The coarse level's weight that :meth:`extract` applies (the constructor's, else the network's)."""
        return float(self.net.descriptor_coarse_weight if self.coarse_weight is None else self.coarse_weight)

    def _dim(self, feats: dict[str, torch.Tensor], levels: tuple[str, ...] | None = None) -> int:
        return int(sum(v.shape[1] for k, v in feats.items() if levels is None or k in levels))


def match_pair(feats0: dict, feats1: dict, **match_kwargs) -> dict[str, np.ndarray]:
    """Mutual-NN match two ``extract`` outputs (with ``frame_descriptors``, from a ``CapsMethod`` with the frame
    search on: at the frames with the most distinctive matches, :func:`~capslight.features.frames.match_best_frame`).
    Returns ``matches (M, 2)``, ``mkpts0``, ``mkpts1`` ``(M, 2)``, ``distances (M,)``; ``match_kwargs`` go to
    :func:`~capslight.features.nearest_neighbours.mutual_nn_match`."""
    for name, f in (("feats0", feats0), ("feats1", feats1)):
        if not isinstance(f, dict) or "descriptors" not in f or "keypoints" not in f:
            raise ValueError(f"{name} must be a dict with 'keypoints' and 'descriptors' (CAPS.extract output)")
    m: Matches = match_best_frame(feats0["descriptors"], feats1["descriptors"],
                                  lambda d0, d1: mutual_nn_match(d0, d1, **match_kwargs),
                                  feats0.get(FRAME_DESCRIPTORS), feats1.get(FRAME_DESCRIPTORS))[0]
    k0, k1 = np.asarray(feats0["keypoints"]), np.asarray(feats1["keypoints"])
    return {"matches": m.indices, "mkpts0": k0[m.indices[:, 0]], "mkpts1": k1[m.indices[:, 1]],
            "distances": m.distances}

