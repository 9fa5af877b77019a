"""CAPS as a feature method: :class:`capslight.features.caps.CAPS` descriptors at any detector's keypoints."""

from __future__ import annotations

import hashlib
from collections import OrderedDict, deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from capslight.descriptor_layout import DESCRIPTOR_LEVELS, check_coarse_weight, descriptor_levels, level_scales
from capslight.features.frames import FRAME_DESCRIPTORS, SELECT_RATIO, frame_grid, similarity_warp, warp_points
from capslight.features.methods import FeatureMethod, MethodConfig, file_fingerprint, register_method
from capslight.features.steering import STEERABLE_DETECTORS, extract_steered, steering_frames
from capslight.image import resize_longer_side, scale_points

__all__ = ["CapsConfig", "CapsMethod", "DENSE_MAPS_MEMO"]

# images whose dense maps CapsMethod.dense_maps keeps (matcher=caps_soft: the images of a scene recur across pairs;
# ~10 MB each at 640 px with 128 + 128 channels)
DENSE_MAPS_MEMO = 16


def _shipped_weights():
    from capslight.pretrained import DEFAULT_WEIGHTS

    return DEFAULT_WEIGHTS


@dataclass
class CapsConfig(MethodConfig):
    # capslight checkpoint or weights file; None: the weights that ship with the package (capslight.pretrained)
    ckpt: str | None = None
    device: str = "cpu"
    # the levels of the descriptor: None or [coarse, fine] (the paper's concatenation), [coarse] or [fine]
    levels: list[str] | None = None
    # the coarse level's weight in the coarse || fine descriptor; None: the checkpoint's model.descriptor_coarse_weight
    coarse_weight: float | None = None
    # the input scales of the descriptor pyramid (CAPS's `scales`); None: the checkpoint's model.descriptor_scales
    scales: list[float] | None = None
    # test-time frame search (capslight.features.frames; not the paper's): each image is also described rotated by
    # each angle (degrees) and scaled by each factor, and a pair is matched at the frames that match best.
    # None / None: off (one description per image, the paper's protocol)
    frame_rotations_deg: list[float] | None = None
    frame_scales: list[float] | None = None
    # keypoint-frame steering (capslight.features.steering; not the paper's): each keypoint described in the image
    # turned by its detector's orientation (this many bins) and resized toward steer_canonical_size px by steer_scales,
    # the frames around each keypoint blended bilinearly. None: off. Needs a detector with orientations and sizes
    # (sift, orb)
    steer_rotation_bins: int | None = None
    steer_scales: list[float] | None = None
    steer_canonical_size: float = 8.0
    # steering: the upright descriptor (turn 0, the same scale blend) beside the steered one, (2 D) per keypoint;
    # needs steer_rotation_bins > 1
    steer_keep_upright: bool = False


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
        # the file the network came from, for the cache key: None when the caller gave the CAPS object
        self.weights_file = None
        if caps is None:
            from capslight.features.caps import CAPS

            caps = CAPS(device=cfg.device) if cfg.ckpt is None else CAPS.from_checkpoint(cfg.ckpt, device=cfg.device)
            self.weights_file = cfg.ckpt or _shipped_weights()
        if cfg.coarse_weight is not None:  # this method's choice, without changing a CAPS shared with others
            caps = caps.with_coarse_weight(cfg.coarse_weight, key="method.coarse_weight")
        if cfg.scales is not None:
            caps = caps.with_scales(cfg.scales, key="method.scales")
        self.caps = caps
        # (F, 2) frames of the search (identity first), None when off
        self.frames = None
        if cfg.frame_rotations_deg is not None or cfg.frame_scales is not None:
            grid = frame_grid(cfg.frame_rotations_deg, cfg.frame_scales)
            self.frames = grid if len(grid) > 1 else None
        self.steering = None
        if cfg.steer_rotation_bins is not None or cfg.steer_scales is not None:
            self.steering = steering_frames(1 if cfg.steer_rotation_bins is None else cfg.steer_rotation_bins,
                                            cfg.steer_scales, cfg.steer_canonical_size)
            if cfg.detector not in STEERABLE_DETECTORS:
                raise ValueError(f"method caps: steering (steer_rotation_bins / steer_scales) needs keypoints with an "
                                 f"orientation and a size, detector one of {STEERABLE_DETECTORS}; got "
                                 f"detector={cfg.detector!r}")
            if self.frames is not None:
                raise ValueError("method caps: steering and the frame search (frame_rotations_deg / frame_scales) "
                                 "do not combine; turn one off")
        if cfg.steer_keep_upright and (self.steering is None or len(self.steering.angles) < 2):
            raise ValueError(f"method caps: steer_keep_upright=True needs steering with turns, "
                             f"steer_rotation_bins > 1; got steer_rotation_bins={cfg.steer_rotation_bins!r}")
        # (image, keypoints, descriptors) of the last two describe calls. The shards benchmark hands every method the
        # same image and keypoint arrays, image 0 then image 1 of a pair, and the level views repeat both calls:
        # remembering two calls (holding the arrays keeps their identities from being reused) lets the level views
        # cost no forward pass.
        self._recent: deque[tuple] = deque(maxlen=2)
        self._maps: OrderedDict[tuple, object] = OrderedDict()  # dense_maps memo: image content -> DenseMaps

    def dense_maps(self, image: np.ndarray):
        """The network's :class:`~capslight.features.caps.DenseMaps` of a uint8 ``(H, W, 3)`` image at this method's
        ``resize`` (``scale`` maps the given image's pixels to the network's), for ``matcher=caps_soft``. The last
        :data:`DENSE_MAPS_MEMO` images are remembered by content, so an image that recurs across pairs goes through
        the network once."""
        from capslight.features.caps import DenseMaps

        image = np.ascontiguousarray(image)
        key = (image.shape, image.dtype.str, hashlib.blake2b(image.tobytes(), digest_size=16).hexdigest())
        if key in self._maps:
            self._maps.move_to_end(key)
            return self._maps[key]
        small, s = resize_longer_side(image, self.cfg.resize)
        m = self.caps.dense_maps(small)
        maps = DenseMaps(m.feats, m.hw, (s[0] * m.scale[0], s[1] * m.scale[1]), tuple(image.shape[:2]))
        self._maps[key] = maps
        while len(self._maps) > DENSE_MAPS_MEMO:
            self._maps.popitem(last=False)
        return maps

    @property
    def min_side(self) -> int:
        """The shortest image side (after ``resize``) the network takes: its coarse stride."""
        return int(self.caps.net.coarse_stride)

    def _describe(self, image, xy):
        if self.steering is not None:
            raise ValueError("method caps with steering describes its own detector's keypoints only (their "
                             "orientations and sizes steer it): use extract(image), or turn steering off")
        return self._describe_scales(image, xy, resize=False)[0]

    def _extract(self, image):
        if self.steering is None:
            return super()._extract(image)
        return extract_steered(image, self.cfg.detector, self.cfg.max_keypoints, self.steering, self._net_describe,
                               self.cfg.steer_keep_upright)

    def _describe_scales(self, image, xy, resize: bool) -> tuple[np.ndarray, dict[float, np.ndarray]]:
        """The descriptor and each pyramid scale's own (``CAPS.extract(return_scales=True)``) of the keypoints ``xy``
        of ``image``: in the given image's pixels, resized to ``cfg.resize`` first when ``resize``, or already in
        the network's. Remembered for the last two calls by the caller's arrays, before any resizing, so that the
        level, weight and one-pass views read them at no forward pass with ``resize`` set too."""
        resize = resize and self.cfg.resize is not None
        for im, pts, resized, desc, by_scale in self._recent:
            if im is image and pts is xy and resized == resize:
                return desc, by_scale
        net_image, net_xy = image, xy
        if resize:
            net_image, s = resize_longer_side(image, self.cfg.resize)
            net_xy = scale_points(np.asarray(xy, np.float32), s)
        out = self._net_extract(net_image, net_xy, return_scales=True)
        desc, by_scale = out["descriptors"], out["descriptors_by_scale"]
        self._recent.append((image, xy, resize, desc, by_scale))
        return desc, by_scale

    def describe_scales(self, image, keypoints) -> dict[float, np.ndarray]:
        """``{scale: (N, D)}``: each scale's descriptors of ``keypoints`` before the pyramid's fusion."""
        return self._describe_scales(image, keypoints, resize=True)[1]

    def _net_extract(self, image, xy, return_scales: bool = False) -> dict:
        # the default passes levels=None: both levels, or the fine one alone for a net without the coarse level
        levels = None if self.levels == DESCRIPTOR_LEVELS else self.levels
        return self.caps.extract(image, keypoints=np.asarray(xy, np.float32), levels=levels,
                                 return_scales=return_scales)

    def _net_describe(self, image, xy):
        return self._net_extract(image, xy)["descriptors"]

    def extract(self, image):
        """The features dict; with the frame search on also ``frame_descriptors`` (:meth:`describe_frames`)."""
        feats = super().extract(image)
        if self.frames is not None:
            feats[FRAME_DESCRIPTORS] = self.describe_frames(image, feats["keypoints"], feats["descriptors"])
        return feats

    def describe_frames(self, image, keypoints, descriptors=None) -> np.ndarray | None:
        """``(N, F, D)`` float16 descriptors of ``keypoints (N, 2)`` under the frame search's ``self.frames``: frame 0
        the image as it is (``descriptors (N, D)`` when given, else described here), frame f the image warped by
        ``self.frames[f]`` (rotation, scale) at the warped keypoints; None when the search is off."""
        if self.frames is None:
            return None
        im, s = resize_longer_side(image, self.cfg.resize)
        xy = scale_points(np.asarray(keypoints, np.float32), s)  # the frame the network describes in
        desc = self.describe(image, keypoints) if descriptors is None else np.asarray(descriptors)
        out = np.empty((len(xy), len(self.frames), desc.shape[1]), np.float16)
        out[:, 0] = desc
        for f, (angle, scale) in enumerate(self.frames[1:], start=1):
            warped, m = similarity_warp(im, angle, scale)
            out[:, f] = self._net_describe(warped, warp_points(xy, m))
        return out

    def describe(self, image, keypoints):
        if self.steering is not None:
            self._describe(image, keypoints)  # raises: steering needs the keypoints' orientations
        return self._describe_scales(image, keypoints, resize=True)[0]

    def one_pass(self) -> _CapsOnePass:
        """The descriptor from the one pass at the given size (row ``caps[1x]``: the paper's), a view of this
        method's pyramid that costs no forward pass when the pyramid contains scale 1."""
        return _CapsOnePass(self)

    def level(self, level: str) -> _CapsView:
        """One level of the coarse || fine descriptor, unit-norm (row ``caps[coarse]`` / ``caps[fine]``)."""
        return _CapsView.of_level(self, level)

    def reweighted(self, coarse_weight: float) -> _CapsView:
        """The coarse || fine descriptor under another coarse weight (row ``caps[w=1]``: the paper's)."""
        return _CapsView.of_weight(self, coarse_weight)

    def _config(self) -> dict[str, Any]:
        return {"detector": self.cfg.detector, "ckpt": file_fingerprint(self.weights_file),
                # only a non-default choice enters the cache key, so caches of the paper's descriptor stay valid
                **({"levels": list(self.levels)} if self.levels != DESCRIPTOR_LEVELS else {}),
                # the checkpoint's own weight is in its fingerprint; an override enters the key
                **({"coarse_weight": self.cfg.coarse_weight} if self.cfg.coarse_weight is not None else {}),
                # likewise the pyramid: an override enters the key (the checkpoint's own is in its fingerprint)
                **({"scales": list(self.caps.descriptor_scales)} if self.cfg.scales is not None else {}),
                # the selection rule's constant too, so that a changed rule does not reuse cached matches
                **({"frames": self.frames.tolist(), "frame_select_ratio": SELECT_RATIO}
                   if self.frames is not None else {}),
                **({"steer": repr(self.steering)} if self.steering is not None else {}),
                **({"steer_keep_upright": True} if self.cfg.steer_keep_upright else {}),
                **self._sp_config()}


class _CapsView(FeatureMethod):
    """A view of a coarse || fine :class:`CapsMethod`'s descriptor that costs no forward pass: one level alone
    (:meth:`CapsMethod.level`) or both under another coarse weight (:meth:`CapsMethod.reweighted`).

    Each level is unit-norm in the parent's descriptor times its :func:`~capslight.descriptor_layout.level_scales`
    factor (1/sqrt(2) at the paper's weight), so a view multiplies each slice it keeps by a constant: the level
    views divide by the parent's factor, a reweighted view trades the parent's factors for the new weight's.
    """

    Config = CapsConfig

    def __init__(self, parent: CapsMethod, suffix: str, keep: slice, factors: np.ndarray, key: dict[str, Any]):
        if parent.levels != DESCRIPTOR_LEVELS:
            raise ValueError(f"level views need the coarse || fine descriptor; the method has {parent.levels}")
        if parent.frames is not None:  # a view would match its slice at one frame only, silently
            raise ValueError("level and weight views of method caps do not support the frame search "
                             "(frame_rotations_deg / frame_scales); evaluate the method itself")
        super().__init__(parent.cfg)
        self.parent, self.suffix = parent, suffix
        self.name = f"{parent.name}[{suffix}]"
        self._keep, self._factors, self._key = keep, factors.astype(np.float32), key

    @classmethod
    def of_level(cls, parent: CapsMethod, level: str) -> _CapsView:
        cc, dim = parent.caps.net.net.coarse_dim, parent.caps.net.descriptor_dim
        keep = slice(0, cc) if level == "coarse" else slice(cc, dim)
        # float32(1 / (1 / sqrt(2))) is float32(sqrt(2)): at the paper's weight each level is the slice times sqrt(2)
        factor = 1.0 / level_scales(parent.caps.descriptor_coarse_weight)[level]
        return cls(parent, level, keep, np.full(keep.stop - keep.start, factor), {"level": level})

    @classmethod
    def of_weight(cls, parent: CapsMethod, coarse_weight: float) -> _CapsView:
        check_coarse_weight("coarse_weight", coarse_weight)
        cc, dim = parent.caps.net.net.coarse_dim, parent.caps.net.descriptor_dim
        have, want = level_scales(parent.caps.descriptor_coarse_weight), level_scales(coarse_weight)
        factors = np.r_[np.full(cc, want["coarse"] / have["coarse"]), np.full(dim - cc, want["fine"] / have["fine"])]
        return cls(parent, f"w={coarse_weight:g}", slice(0, dim), factors, {"view_coarse_weight": coarse_weight})

    def describe(self, image, keypoints):
        return self.parent.describe(image, keypoints)[:, self._keep] * self._factors

    def _describe(self, image, xy):
        return self.parent._describe(image, xy)[:, self._keep] * self._factors

    def _config(self) -> dict[str, Any]:
        return {**self.parent._config(), **self._key}


class _CapsOnePass(FeatureMethod):
    """A view of a :class:`CapsMethod` with a descriptor pyramid: scale 1's own descriptor (the paper's one pass),
    read from the parent's extraction (:meth:`CapsMethod.describe_scales`)."""

    Config = CapsConfig

    def __init__(self, parent: CapsMethod):
        scales = parent.caps.descriptor_scales
        if 1.0 not in scales:
            raise ValueError(f"the one-pass view needs scale 1 in the pyramid; the method has scales {list(scales)}")
        if parent.frames is not None:
            raise ValueError("the one-pass view of method caps does not support the frame search "
                             "(frame_rotations_deg / frame_scales); evaluate the method itself")
        super().__init__(parent.cfg)
        self.parent = parent
        self.name = f"{parent.name}[1x]"

    def describe(self, image, keypoints):
        return self.parent.describe_scales(image, keypoints)[1.0]

    def _describe(self, image, xy):
        return self.parent._describe_scales(image, xy, resize=False)[1][1.0]

    def _config(self) -> dict[str, Any]:
        return {**self.parent._config(), "scales": [1.0]}
