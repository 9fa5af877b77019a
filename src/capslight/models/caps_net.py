"""The CAPS network with coarse-to-fine matching (Sec. 3.3, 3.5).

By default (``model.matching.normalize = true``) descriptors are L2-normalised per location before any
correlation; the authors' implementation does not normalise and has no temperature (``normalize = false``,
``temperature = 1``, see ``docs/reference-differences.md``). The correlation of unit vectors lies in [-1, 1], so
the temperature sets how peaked the match distribution can get: the default ``model.matching.temperature = 0.1``
allows a probability ratio of up to ``e^20`` between the best and the worst cell, enough for a sub-cell peak, while
a random network still starts from a broad distribution whose gradient reaches many cells (with T = 1 the
distribution can never be sharper than a factor ``e^2``, and a small network does not learn).

``forward`` (training) produces, for queries ``query0`` in image 0:

* coarse 0->1: expectation over the whole coarse map of image 1 -> ``xy1_c``, ``std1_c``;
* coarse 1->0 (cycle): the coarse descriptor of image 1 sampled at ``xy1_c`` (``model.matching.cycle =
  capslight``) or at the fine window's centre ``center1_f`` (``reference``: the coarse peak) matched over image 0's
  coarse map;
* fine 0->1: expectation in the fine window (``model.matching.window``: ``grid``, an ``n x n`` block of cells,
  ``n`` even and about ``window_frac * min(fine h, w)``; ``reference``, bilinear samples) centred at the coarse
  peak (``window_center = argmax``, the paper) or the coarse expectation, detached -> ``xy1_f``;
* fine 1->0 (cycle): the fine descriptor of image 1 at ``xy1_f`` matched in image 0's window centred at the
  coarse 1->0 peak (``cycle = capslight``) or at the query itself (``reference``: the window always contains the
  target of the cycle).

With ``coarse_to_fine = False`` (ablation ``no_c2f``) the network has no coarse head and the fine level is
matched over the whole fine map. Keys follow ``docs/contracts.md`` ("Network outputs").
:meth:`CAPSNet.forward_from_features` is the same pass on precomputed maps (the benchmark times it alone).
"""

from __future__ import annotations

import copy
import inspect
import math
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from capslight.config.schema import cfg_get
from capslight.descriptor_layout import check_coarse_weight, check_descriptor_scales, descriptor_levels, level_scales
from capslight.geometry import check_points_inside, sample_at_pixels
from capslight.models.backbone import COARSE_STRIDE, FINE_STRIDE, ResUNet, covered_hw
from capslight.models.matching_layer import WINDOW_DENSE_MAX_ELEMS, Matcher, MatchResult

__all__ = ["CAPSNet", "CYCLES", "INPUT_NORM", "PAIR_BATCHNORM", "PIXEL_CONVENTIONS", "TEST_FINE_SEARCH",
           "standardize_channels"]

PAIR_BATCHNORM = ("joint", "separate")
# capslight: align_corners=False, w/2 normalisation, border padding of the sampled descriptors | reference: the
# authors' align_corners=True, (w-1)/2 normalisation, zero padding; both also set the decoder's up-sampling
# (capslight.geometry states them).
PIXEL_CONVENTIONS = ("capslight", "reference")
TEST_FINE_SEARCH = ("window", "full")
INPUT_NORM = ("imagenet", "instance")
CYCLES = ("capslight", "reference")


def standardize_channels(image: torch.Tensor, eps: float = 1e-10) -> torch.Tensor:
    """``(B, C, H, W)`` -> each image's channels shifted and scaled to zero mean and unit deviation over its pixels.

    Invariant to ``a_c x + b_c`` per image and channel (``a_c > 0``), so to the ImageNet normalisation before it
    and to a global exposure change. torch's ``instance_norm`` without affine parameters; ``eps`` (added to the
    variance, the square of the deviation floor) keeps a flat channel finite (it becomes 0).
    """
    if image.ndim != 4:
        raise ValueError(f"image must be (B, C, H, W); got {tuple(image.shape)}")
    x = image if image.dtype == torch.float64 else image.float()  # half precision: the statistics in float32
    return F.instance_norm(x, eps=eps).to(image.dtype)


class CAPSNet(nn.Module):
    """ResUNet features + differentiable coarse-to-fine matching.

    Args:
        backbone: ``resnet18`` | ``resnet34`` | ``resnet50``.
        weights: None | ``"imagenet"`` | a torchvision ResNet state-dict file.
        coarse_dim, fine_dim: descriptor dimensions of the two levels.
        similarity, temperature: of the matching layer (see :mod:`capslight.models.matching_layer`).
        window_frac: fine window side as a fraction of the fine map's shorter side.
        window_center: ``argmax`` (the paper) | ``expectation`` of the coarse distribution.
        window_impl, window_dense_max_elems: how the grid window's scores are computed (``auto`` | ``dense`` |
            ``lowmem``, see :func:`~capslight.models.matching_layer.match_window`).
        coarse_to_fine: False: single-scale ablation (only the fine map, searched over the whole image).
        channels_last: channels-last memory format for the backbone.
        normalize: L2-normalise the dense maps and the sampled query descriptors (False: the authors' raw maps).
        std_mode: ``total_px`` | ``reference`` (:func:`~capslight.models.matching_layer.match_std`).
        cycle: ``capslight`` | ``reference``: where the backward (cycle) matches start (module docstring).
        window: ``grid`` | ``reference``: the fine window (:class:`~capslight.models.matching_layer.Matcher`).
        decoder: ``light`` | ``reference`` (:mod:`capslight.models.backbone`).
        pair_batchnorm: ``joint``: the two images of a pair go through the backbone as one batch (BatchNorm
            statistics over both) | ``separate``: two passes, statistics per image (the authors').
        test_fine_search: test-time fine nearest neighbour in the ``window`` around the coarse peak | over the
            ``full`` fine map (the authors').
        coarse_stride: 16 (the paper) | 8 (``layer3`` dilated: a coarse map twice as fine, for small images).
            Every pixel conversion of the coarse level (sampling, coarse matches, the fine window's centre)
            follows it; :attr:`strides` gives both levels'.
        coarse_source: ``layer3`` | ``decoder``: at stride 8, what the coarse head reads (``layer3`` dilated, or
            the decoder's stride-8 map with ``layer3`` strided; :mod:`capslight.models.backbone`).
        descriptor_coarse_weight: the weight of the unit coarse descriptor against the unit fine one in the
            test-time descriptor (:meth:`describe`); 1 is the paper's plain concatenation. Training does not use it.
        descriptor_scales: the input scales of the test-time descriptor (:class:`capslight.features.caps.CAPS`
            describes each image at every scale and fuses the descriptors by :meth:`fuse_scales`); ``(1.0,)`` is the
            paper's one pass. Training does not use it; it travels with the checkpoint.
        input_norm: ``imagenet`` (the paper: the backbone reads the ImageNet-normalised image as given) |
            ``instance`` (:func:`standardize_channels` first: invariant to a global gain and offset per channel).
        pixel_convention: ``capslight`` | ``reference`` (:data:`PIXEL_CONVENTIONS`): how pixels map to cells of
            every map, in sampling, matching, the reference std's units and the decoder's up-sampling.
        variance: ``two_pass`` | ``one_pass`` (the authors' ``E[u^2] - E[u]^2``; with ``std_mode=reference``).
        layer3_blocks: None (all of the backbone's ``layer3`` blocks, the paper's) | ``n``: its first ``n`` only
            (:class:`~capslight.models.backbone.ResUNet`).

    The network runs in the dtype of its parameters and input: float32 maps under bf16 autocast, float64 maps for a
    float64 network (``.double()``), end to end.
    """

    def __init__(self, backbone: str = "resnet18", weights: str | None = None, coarse_dim: int = 128,
                 fine_dim: int = 128, similarity: str = "correlation", temperature: float = 0.1,
                 window_frac: float = 0.125, window_center: str = "argmax", coarse_to_fine: bool = True,
                 channels_last: bool = False, window_impl: str = "auto",
                 window_dense_max_elems: int = WINDOW_DENSE_MAX_ELEMS, normalize: bool = True,
                 std_mode: str = "total_px", cycle: str = "reference", window: str = "grid",
                 decoder: str = "light", pair_batchnorm: str = "separate", test_fine_search: str = "window",
                 coarse_stride: int = COARSE_STRIDE, coarse_source: str = "layer3",
                 descriptor_coarse_weight: float = 1.0, input_norm: str = "imagenet",
                 pixel_convention: str = "capslight", variance: str = "two_pass",
                 descriptor_scales: tuple[float, ...] | list[float] = (1.0,), layer3_blocks: int | None = None):
        super().__init__()
        # (the backbone checks its own arguments, coarse_stride included)
        for key, value, allowed in (("model.matching.window_center", window_center, ("argmax", "expectation")),
                                    ("model.matching.cycle", cycle, CYCLES),
                                    ("model.pair_batchnorm", pair_batchnorm, PAIR_BATCHNORM),
                                    ("model.test_fine_search", test_fine_search, TEST_FINE_SEARCH),
                                    ("model.input_norm", input_norm, INPUT_NORM),
                                    ("model.pixel_convention", pixel_convention, PIXEL_CONVENTIONS)):
            if value not in allowed:
                raise ValueError(f"{key}={value!r} is not one of {allowed}")
        if not 0 < window_frac <= 1:
            raise ValueError(f"model.matching.window_frac={window_frac} must be in (0, 1]")
        check_coarse_weight("model.descriptor_coarse_weight", descriptor_coarse_weight)
        self.descriptor_scales = check_descriptor_scales("model.descriptor_scales", descriptor_scales)
        self.pixel_convention = pixel_convention
        self.align_corners = pixel_convention == "reference"
        self.padding_mode = "zeros" if self.align_corners else "border"
        self.net = ResUNet(backbone, weights, coarse_dim, fine_dim, with_coarse=coarse_to_fine,
                           channels_last=channels_last, decoder=decoder, coarse_stride=coarse_stride,
                           coarse_source=coarse_source, align_corners=self.align_corners,
                           layer3_blocks=layer3_blocks)
        self.coarse_stride = int(coarse_stride)
        self.strides = {"coarse": self.coarse_stride, "fine": FINE_STRIDE}  # pixels per cell of each level
        self.matcher = Matcher(similarity, temperature, window_impl, window_dense_max_elems, std_mode=std_mode,
                               window=window, window_frac=window_frac, variance=variance,
                               align_corners=self.align_corners)
        self.window_frac = float(window_frac)
        self.window_center = window_center
        self.coarse_to_fine = bool(coarse_to_fine)
        self.normalize = bool(normalize)
        self.cycle = cycle
        self.pair_batchnorm = pair_batchnorm
        self.test_fine_search = test_fine_search
        self.descriptor_coarse_weight = float(descriptor_coarse_weight)
        self.input_norm = input_norm

    @classmethod
    def from_config(cls, cfg: Any) -> CAPSNet:
        """Build from ``cfg.model`` (a :class:`~capslight.config.schema.ModelConfig` or a mapping with its keys)."""
        bb, m = cfg_get(cfg, "backbone", {}), cfg_get(cfg, "matching", {})
        params = inspect.signature(cls.__init__).parameters

        def get(node: Any, key: str, arg: str | None = None) -> Any:  # a key absent from cfg: the constructor's default
            return cfg_get(node, key, params[arg or key].default)

        return cls(
            backbone=get(bb, "name", "backbone"), weights=get(bb, "weights"),
            coarse_dim=int(get(bb, "coarse_dim")), fine_dim=int(get(bb, "fine_dim")),
            similarity=get(m, "similarity"), temperature=float(get(m, "temperature")),
            window_frac=float(get(m, "window_frac")), window_center=get(m, "window_center"),
            coarse_to_fine=bool(get(cfg, "coarse_to_fine")), channels_last=bool(get(cfg, "channels_last")),
            window_impl=get(m, "window_impl"), window_dense_max_elems=int(get(m, "window_dense_max_elems")),
            normalize=bool(get(m, "normalize")), std_mode=get(m, "std_mode"), cycle=get(m, "cycle"),
            window=get(m, "window"), decoder=get(cfg, "decoder"), pair_batchnorm=get(cfg, "pair_batchnorm"),
            test_fine_search=get(cfg, "test_fine_search"), coarse_stride=int(get(cfg, "coarse_stride")),
            coarse_source=get(cfg, "coarse_source"),
            descriptor_coarse_weight=float(get(cfg, "descriptor_coarse_weight")),
            input_norm=get(cfg, "input_norm"), pixel_convention=get(cfg, "pixel_convention"),
            variance=get(m, "variance"), layer3_blocks=get(bb, "layer3_blocks"),
            descriptor_scales=tuple(float(v) for v in get(cfg, "descriptor_scales")),
        )

    @property
    def descriptor_dim(self) -> int:
        """Length of :meth:`describe`'s descriptors: ``Cc + Cf`` (``Cf`` without the coarse level)."""
        return self.net.coarse_dim + self.net.fine_dim

    # ----------------------------------------------------------------------------------------------- features
    def features(self, image: torch.Tensor) -> dict[str, torch.Tensor]:
        """``image (B, 3, H, W)`` -> float32 maps (float64 for a float64 network), unit-norm per location (raw with
        ``normalize=False``).

        ``{"coarse": (B, Cc, H/s, W/s), "fine": (B, Cf, H/4, W/4)}`` (``s``: the coarse stride; sides rounded up
        when ``H, W`` are not multiples of 16, see :mod:`capslight.models.backbone`); no ``"coarse"`` without the
        coarse level.
        """
        maps = self.net(standardize_channels(image) if self.input_norm == "instance" else image)
        # At least float32: under bf16 autocast the norm of 128 bf16 squares loses precision. float64 stays float64.
        maps = {k: v if v.dtype == torch.float64 else v.float() for k, v in maps.items()}
        if not self.normalize:
            return maps
        return {k: F.normalize(v, dim=1) for k, v in maps.items()}

    def _sample(self, fmap: torch.Tensor, xy: torch.Tensor, level: str, unit: bool | None = None) -> torch.Tensor:
        """Descriptors ``(B, N, C)`` bilinearly sampled at pixel coords ``xy`` of the level's map, L2-normalised
        when ``unit`` (default: ``self.normalize``)."""
        d = sample_at_pixels(fmap, xy, covered_hw(fmap, self.strides[level]), self.align_corners, self.padding_mode)
        return F.normalize(d, dim=-1) if (self.normalize if unit is None else unit) else d

    def describe(self, feats: dict[str, torch.Tensor], xy: torch.Tensor, image_hw: tuple[int, int],
                 levels: tuple[str, ...] | list[str] | None = None,
                 coarse_weight: float | None = None) -> torch.Tensor:
        """Hierarchical descriptors ``(B, N, Cc + Cf)`` at pixel coords ``xy (B, N, 2)`` of an image.

        Coarse and fine descriptors are sampled bilinearly, each L2-normalised (also with ``normalize=False``:
        this is the test-time descriptor for nearest-neighbour matching), and concatenated as ``[w c, f] /
        sqrt(w^2 + 1)``, so the result has unit norm; ``w = coarse_weight`` (default
        ``self.descriptor_coarse_weight``), and ``w = 1`` is the paper's test-time descriptor (each level scaled by
        1/sqrt(2)). ``levels`` picks a subset (``("coarse",)`` or ``("fine",)``: one unit descriptor of that
        level), e.g. to see what each level adds.
        """
        check_points_inside("xy", xy, image_hw)
        wanted = descriptor_levels(levels)
        missing = [k for k in wanted if k not in feats]
        if levels is not None and missing:
            raise ValueError(f"levels={list(wanted)} but feats has no {missing} (keys {list(feats)})")
        parts = {k: self._sample(feats[k], xy, k, unit=True) for k in wanted if k in feats}
        if not parts:
            raise ValueError(f"feats has neither 'coarse' nor 'fine' (keys {list(feats)})")
        if len(parts) == 1:
            return next(iter(parts.values()))
        if coarse_weight is None:  # the network's own, checked at construction
            w = self.descriptor_coarse_weight
        else:
            check_coarse_weight("coarse_weight", coarse_weight)
            w = coarse_weight
        # w = 1 multiplies by exactly 1: the paper's descriptor to the bit
        return torch.cat([parts["coarse"] * w, parts["fine"]], -1) / math.sqrt(w * w + 1.0)

    def fuse_scales(self, descriptors: list[torch.Tensor] | tuple[torch.Tensor, ...],
                    levels: tuple[str, ...] | list[str] | None = None,
                    coarse_weight: float | None = None) -> torch.Tensor:
        """One descriptor ``(..., D)`` from :meth:`describe`'s descriptors of the same points at several input scales
        (a list of ``(..., D)``, all with the same ``levels`` and ``coarse_weight``).

        Each level is fused on its own: the level's unit descriptors summed over the scales, re-normalised, and put
        back at its factor of the layout (:func:`~capslight.descriptor_layout.level_scales`), so the result has
        :meth:`describe`'s layout and unit norm, and a view of one level (``caps[coarse]``) stays a unit descriptor.
        One scale is returned as it is.
        """
        if not descriptors:
            raise ValueError("fuse_scales needs at least one descriptor array")
        if len(descriptors) == 1:
            return descriptors[0]
        shapes = {tuple(d.shape) for d in descriptors}
        if len(shapes) != 1:
            raise ValueError(f"fuse_scales: the descriptors' shapes differ: {sorted(shapes)}")
        total = torch.stack(list(descriptors)).sum(0)
        split = self.net.coarse_dim  # 0 without the coarse level
        both = split > 0 and descriptor_levels(levels) == ("coarse", "fine")
        if not both:
            return F.normalize(total, dim=-1)  # one level: one unit descriptor
        if total.shape[-1] != self.descriptor_dim:
            raise ValueError(f"fuse_scales: coarse || fine descriptors have {self.descriptor_dim} dimensions; "
                             f"got {total.shape[-1]}")
        w = self.descriptor_coarse_weight if coarse_weight is None else coarse_weight
        f = level_scales(w)
        return torch.cat([F.normalize(total[..., :split], dim=-1) * f["coarse"],
                          F.normalize(total[..., split:], dim=-1) * f["fine"]], -1)

    # ------------------------------------------------------------------------------------------------ helpers
    def _check_inputs(self, image0: torch.Tensor, image1: torch.Tensor, query0: torch.Tensor) -> None:
        for name, im in (("image0", image0), ("image1", image1)):
            if im.ndim != 4 or im.shape[1] != 3:
                raise ValueError(f"{name} must be (B, 3, H, W); got {tuple(im.shape)}")
            if min(im.shape[-2:]) < self.coarse_stride:
                raise ValueError(f"{name} is {im.shape[-1]}x{im.shape[-2]}, smaller than the stride "
                                 f"{self.coarse_stride}")
        if query0.ndim != 3 or query0.shape[-1] != 2:
            raise ValueError(f"query0 must be (B, N, 2); got {tuple(query0.shape)}")
        if not image0.shape[0] == image1.shape[0] == query0.shape[0]:
            raise ValueError(f"batch sizes differ: image0 {image0.shape[0]}, image1 {image1.shape[0]}, "
                             f"query0 {query0.shape[0]}")
        check_points_inside("query0", query0, tuple(image0.shape[-2:]))

    def pair_features(self, image0: torch.Tensor,
                      image1: torch.Tensor) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
        """:meth:`features` of both images: one backbone pass over the concatenated pair (``pair_batchnorm =
        joint``, when the shapes agree) or one pass per image (``separate``, or images of different sizes)."""
        if self.pair_batchnorm == "joint" and image0.shape == image1.shape:
            # One backbone pass for both images (and batch-norm statistics over the pair).
            both = self.features(torch.cat([image0, image1], 0))
            b = image0.shape[0]
            return {k: v[:b] for k, v in both.items()}, {k: v[b:] for k, v in both.items()}
        return self.features(image0), self.features(image1)

    def _center(self, m: MatchResult) -> torch.Tensor:
        return (m.peak_xy if self.window_center == "argmax" else m.xy).detach()

    # ------------------------------------------------------------------------------------------------ forward
    def forward(self, image0: torch.Tensor, image1: torch.Tensor, query0: torch.Tensor) -> dict[str, Any]:
        """Training forward pass; see the module docstring and ``docs/contracts.md`` for the keys.

        Args:
            image0, image1: ``(B, 3, H, W)`` ImageNet-normalised images.
            query0: ``(B, N, 2)`` pixel coordinates in image 0.
        """
        self._check_inputs(image0, image1, query0)
        feats0, feats1 = self.pair_features(image0, image1)
        return self.forward_from_features(feats0, feats1, query0)

    def forward_from_features(self, feats0: dict[str, torch.Tensor], feats1: dict[str, torch.Tensor],
                              query0: torch.Tensor) -> dict[str, Any]:
        """The matching part of :meth:`forward` on precomputed :meth:`features` maps (differentiable in them).

        ``feats0``/``feats1``: ``{"coarse": (B, Cc, hc, wc), "fine": (B, Cf, h4, w4)}`` (coarse stride ``s``: ``hc =
        ceil(H / s)``; no ``"coarse"`` without the coarse level); ``query0 (B, N, 2)`` pixels of image 0. Returns
        the keys of :meth:`forward`.
        """
        f0, f1 = feats0["fine"], feats1["fine"]
        check_points_inside("query0", query0, covered_hw(f0, FINE_STRIDE))
        out: dict[str, Any] = {"feats0": feats0, "feats1": feats1}
        d0_f = self._sample(f0, query0, "fine")
        if not self.coarse_to_fine:
            fwd = self.matcher.full(d0_f, f1, FINE_STRIDE)
            bwd = self.matcher.full(self._sample(f1, fwd.xy, "fine"), f0, FINE_STRIDE)
        else:
            c0, c1 = feats0["coarse"], feats1["coarse"]
            fwd_c = self.matcher.full(self._sample(c0, query0, "coarse"), c1, self.coarse_stride)
            center1 = self._center(fwd_c)
            # capslight: the cycle starts at the (differentiable) coarse expectation; reference: at the window
            # centre, the coarse peak.
            start1 = fwd_c.xy if self.cycle == "capslight" else center1
            bwd_c = self.matcher.full(self._sample(c1, start1, "coarse"), c0, self.coarse_stride)
            fwd = self.matcher.window(d0_f, f1, center1, FINE_STRIDE)
            # reference: the backward window is centred on the query, so it always contains the cycle's target.
            center0 = self._center(bwd_c) if self.cycle == "capslight" else query0.detach()
            bwd = self.matcher.window(self._sample(f1, fwd.xy, "fine"), f0, center0, FINE_STRIDE)
            out.update(xy1_c=fwd_c.xy, std1_c=fwd_c.std, xy0_c_cycle=bwd_c.xy, std0_c_cycle=bwd_c.std,
                       center1_f=center1)
        out.update(xy1_f=fwd.xy, std1_f=fwd.std, xy0_f_cycle=bwd.xy, std0_f_cycle=bwd.std)
        return out

    # ------------------------------------------------------------------------------------------ test time
    def soft_match_features(self, feats0: dict[str, torch.Tensor], feats1: dict[str, torch.Tensor],
                            query0: torch.Tensor, temperature: float | None = None) -> dict[str, torch.Tensor]:
        """The training-time soft matching of ``query0 (B, N, 2)`` into image 1, forward direction only.

        The forward half of :meth:`forward_from_features` (same values; differentiable in the maps): the coarse
        expectation over the whole coarse map of image 1, then the fine expectation in the window at the coarse
        peak (``window_center``), or over the whole fine map without the coarse level. ``temperature``: the
        softmax temperature of both levels (None: the network's ``model.matching.temperature``; the coarse peak,
        and so the window, does not depend on it). Returns ``xy1 (B, N, 2)``
        (pixels of the network's input, anywhere in the maps' extent, not at a keypoint), ``var1 (B, N)`` (the fine
        distribution's total variance, pixels^2) and ``std1 (B, N)`` (its
        :func:`~capslight.models.matching_layer.match_std`: ``sqrt(var1)`` for ``std_mode=total_px``); with the coarse
        level also ``xy1_c``, ``std1_c`` (coarse) and ``center1_f`` (the fine window's centre).
        """
        f0, f1 = feats0["fine"], feats1["fine"]
        check_points_inside("query0", query0, covered_hw(f0, FINE_STRIDE))
        matcher = self.matcher
        if temperature is not None:
            if not temperature > 0:
                raise ValueError(f"temperature={temperature} must be > 0")
            matcher = copy.copy(self.matcher)  # the same settings at another temperature; the network's unchanged
            matcher.temperature = float(temperature)
        d0_f = self._sample(f0, query0, "fine")
        out: dict[str, torch.Tensor] = {}
        if not self.coarse_to_fine:
            fwd = matcher.full(d0_f, f1, FINE_STRIDE)
        else:
            fwd_c = matcher.full(self._sample(feats0["coarse"], query0, "coarse"), feats1["coarse"],
                                 self.coarse_stride)
            center1 = self._center(fwd_c)
            fwd = matcher.window(d0_f, f1, center1, FINE_STRIDE)
            out.update(xy1_c=fwd_c.xy, std1_c=fwd_c.std, center1_f=center1)
        out.update(xy1=fwd.xy, var1=fwd.var, std1=fwd.std)
        return out

    @torch.no_grad()
    def match_features(self, feats0: dict[str, torch.Tensor], feats1: dict[str, torch.Tensor],
                       query0: torch.Tensor) -> dict[str, torch.Tensor]:
        """Nearest-neighbour matching of ``query0 (B, N, 2)`` with precomputed :meth:`features`.

        Coarse NN over the whole coarse map, then the fine NN in the window around it (``test_fine_search =
        window``) or over the whole fine map (``full``, the authors'; also without the coarse level). Returns
        ``xy1 (B, N, 2)`` (the most probable fine candidate: a cell centre, or a sample point of the reference
        window), ``score (B, N)`` (its probability in the fine distribution it was taken from), ``std (B, N)`` (of
        that distribution), ``xy1_c`` (coarse NN, only with the coarse level).
        """
        f0, f1 = feats0["fine"], feats1["fine"]
        d0_f = self._sample(f0, query0, "fine")
        out: dict[str, torch.Tensor] = {}
        if "coarse" in feats0 and "coarse" in feats1 and self.coarse_to_fine:
            m_c = self.matcher.full(self._sample(feats0["coarse"], query0, "coarse"), feats1["coarse"],
                                    self.coarse_stride)
            out["xy1_c"] = m_c.peak_xy
            if self.test_fine_search == "window":
                m = self.matcher.window(d0_f, f1, self._center(m_c), FINE_STRIDE)
            else:
                m = self.matcher.full(d0_f, f1, FINE_STRIDE)
        else:
            m = self.matcher.full(d0_f, f1, FINE_STRIDE)
        out.update(xy1=m.peak_xy, score=m.peak_prob, std=m.std)
        return out

    @torch.no_grad()
    def match(self, image0: torch.Tensor, image1: torch.Tensor,
              query0: torch.Tensor) -> dict[str, torch.Tensor]:
        """Test-time matching of ``query0 (B, N, 2)`` of image 0 into image 1 (:meth:`match_features`)."""
        self._check_inputs(image0, image1, query0)
        feats0, feats1 = self.pair_features(image0, image1)
        return self.match_features(feats0, feats1, query0)
