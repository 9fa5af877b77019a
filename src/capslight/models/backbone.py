"""ResUNet feature extractor of CAPS (Sec. 3.5): a torchvision ResNet truncated after ``layer3``.

Two decoders (``model.decoder``):

* ``light`` (capslight's default): coarse head one 1x1 convolution on ``layer3`` (stride 16) -> ``coarse_dim``;
  fine head: ``layer3`` reduced to ``layer2``'s width by a 3x3 conv-BN-ReLU *then* up-sampled x2 and fused with
  ``layer2`` (stride 8), the same again with ``layer1`` (stride 4), then a plain 1x1 convolution -> ``fine_dim``.
  Decoder widths follow the backbone (``layer2``/``layer1`` channels). Convolving before up-sampling runs the 3x3
  convolutions at the lower resolution.
* ``reference`` (the authors' ResUNet): every convolution has a bias and is followed by BatchNorm + ELU, heads
  included; each decoder stage up-samples x2 *first* and then applies its 3x3 convolution at the higher resolution;
  fixed decoder widths 512 (stride 8) and 256 (stride 4); skip features come first in each concatenation. For
  ResNet-50 the widths are the same as ``light``'s; for ResNet-18/34 they are wider.

Either decoder up-samples bilinearly with the ``align_corners`` of the pixel convention (``model.pixel_convention``,
:mod:`capslight.geometry`): ``False`` keeps "a cell is a pixel area" across strides; the authors' ``True`` puts the
first and last cells of both maps on each other, so the fine map's content moves by up to half a coarse cell.

**Coarse stride** (``model.coarse_stride``): 16 (the paper: ``layer3``'s output) or 8, for small training images
(a 240x320 image has a 15x20 coarse map at 16, 30x40 at 8): ``layer3`` then keeps ``layer2``'s resolution, its
stride-2 convolutions become stride 1 and the 3x3 convolutions of its later blocks dilation 2 (what torchvision's
``replace_stride_with_dilation`` does; torchvision refuses it for the BasicBlock of ResNet-18/34, so
:func:`dilate_layer` does it for every block type). The weights are unchanged in shape (ImageNet weights load as
they are); the decoder's ``layer3`` -> ``layer2`` up-sampling is then the identity.

**Coarse source** (``model.coarse_source``, stride 8 only): ``layer3`` (the above) or ``decoder``: ``layer3`` keeps
its stride 16 and the coarse head reads the decoder's stride-8 map instead (the ``fuse2`` output: ``layer3``
up-sampled and fused with ``layer2``, which the fine branch computes anyway). Dilating ``layer3`` runs its
convolutions on 4x the cells, the largest cost of a stride-8 training step on a CPU; the decoder source keeps the
step close to stride 16's. Its coarse head reads ``layer2``'s width (``light``) or 512 channels (``reference``),
so its weights are not interchangeable with the ``layer3`` source's.

**Any image size.** The input is zero-padded at the bottom and right to a multiple of ``layer3``'s stride (16, or 8
when dilated; zero is the ImageNet mean after normalisation), and each map is cropped back to ``ceil(H / stride) x
ceil(W / stride)`` cells: the cells that overlap the real image. Because the padding is only bottom/right, cell
``(i, j)`` of a stride-``s`` map is still centred on pixel ``(s*j + (s-1)/2, s*i + (s-1)/2)`` (the convention of
:mod:`capslight.geometry`). For an image whose sides are multiples of 16 (every training image) nothing is padded
and a map has exactly ``H/s x W/s`` cells. For other sizes a map of ``h`` cells covers ``h * s >= H`` pixels, so
sample it with ``image_hw = (h * s, w * s)`` (:func:`covered_hw`), which is what
:class:`~capslight.models.caps_net.CAPSNet` does.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
import torchvision
from torch import nn

__all__ = ["ResUNet", "COARSE_STRIDE", "COARSE_STRIDES", "COARSE_SOURCES", "FINE_STRIDE", "DECODERS", "covered_hw",
           "dilate_layer", "load_resnet_weights", "IMAGENET_WEIGHTS", "LAYER3_BLOCKS", "layer3_blocks_error"]

COARSE_STRIDE = 16  # the default (the paper's)
COARSE_STRIDES = (16, 8)
COARSE_SOURCES = ("layer3", "decoder")  # what the coarse head reads at stride 8 (module docstring)
FINE_STRIDE = 4
# Channels of (layer1, layer2, layer3) of the torchvision ResNets.
_CHANNELS = {"resnet18": (64, 128, 256), "resnet34": (64, 128, 256), "resnet50": (256, 512, 1024)}
# Blocks of layer3 in the torchvision ResNets (model.backbone.layer3_blocks keeps the first n).
LAYER3_BLOCKS = {"resnet18": 2, "resnet34": 6, "resnet50": 6}
# ResNet parts we keep; everything else (layer4, fc) is dropped.
_KEPT_PREFIXES = ("conv1.", "bn1.", "layer1.", "layer2.", "layer3.")
DECODERS = ("light", "reference")
_REFERENCE_WIDTHS = (256, 512)  # the authors' decoder widths at stride 4 and stride 8, for every backbone


def covered_hw(fmap: torch.Tensor, stride: int) -> tuple[int, int]:
    """Pixel extent ``(h * stride, w * stride)`` that a ``(B, C, h, w)`` map of the given stride addresses."""
    return int(fmap.shape[-2]) * stride, int(fmap.shape[-1]) * stride


def dilate_layer(layer: nn.Sequential, dilation: int = 2) -> None:
    """Turn a ResNet stage's stride 2 into dilation, in place (torchvision's ``replace_stride_with_dilation``).

    The first block keeps dilation 1 with its stride-2 convolutions (3x3 and the 1x1 down-sampling) set to stride 1;
    every 3x3 convolution of the later blocks gets dilation and padding ``dilation``. Parameters are untouched.
    """
    for m in layer[0].modules():
        if isinstance(m, nn.Conv2d) and m.stride == (2, 2):
            m.stride = (1, 1)
    for block in list(layer)[1:]:
        for m in block.modules():
            if isinstance(m, nn.Conv2d) and m.kernel_size == (3, 3):
                m.dilation, m.padding = (dilation, dilation), (dilation, dilation)


class _ConvBNReLU(nn.Sequential):
    def __init__(self, cin: int, cout: int, k: int = 3):
        conv = nn.Conv2d(cin, cout, k, padding=k // 2, bias=False)
        super().__init__(conv, nn.BatchNorm2d(cout), nn.ReLU(True))


class _ConvBNELU(nn.Sequential):
    """The reference decoder's unit: convolution with bias, BatchNorm, ELU."""

    def __init__(self, cin: int, cout: int, k: int = 3):
        super().__init__(nn.Conv2d(cin, cout, k, padding=k // 2, bias=True), nn.BatchNorm2d(cout), nn.ELU(True))


# model.backbone.weights -> torchvision's weights enum member: "imagenet" is torchvision's DEFAULT (IMAGENET1K_V2 for
# ResNet-50, V1 for ResNet-18/34, which have no V2); "imagenet_v1" is what torchvision <= 0.12's pretrained=True
# gave, so what the authors trained from.
IMAGENET_WEIGHTS = {"imagenet": "DEFAULT", "imagenet_v1": "IMAGENET1K_V1", "imagenet_v2": "IMAGENET1K_V2"}


def load_resnet_weights(resnet: nn.Module, name: str, weights: str | None) -> None:
    """Fill a torchvision ResNet from ``weights``: None (random init), one of :data:`IMAGENET_WEIGHTS` or a
    state-dict file.

    Raises:
        RuntimeError: ImageNet weights cannot be obtained (offline and not cached); the message says how
            to pass a local file instead.
        ValueError: the local file is missing or lacks keys of the truncated ResNet (naming the file).
    """
    if weights is None:
        return
    if weights.lower() in IMAGENET_WEIGHTS:
        members = torchvision.models.get_model_weights(name)
        member = IMAGENET_WEIGHTS[weights.lower()]
        if member != "DEFAULT" and member not in members.__members__:
            raise ValueError(f"model.backbone.weights={weights!r}: torchvision has no {member} weights for {name} "
                             f"(it has {', '.join(members.__members__)})")
        enum = members[member] if member != "DEFAULT" else members.DEFAULT
        try:
            state = enum.get_state_dict(progress=False, check_hash=True)
        except Exception as exc:  # URLError, HTTPError, OSError, hash mismatch: all mean "no weights here"
            raise RuntimeError(
                f"could not obtain the ImageNet weights of {name} ({type(exc).__name__}: {exc}). This "
                f"machine is probably offline and the weights are not in the torch hub cache. Download "
                f"{enum.url} elsewhere and pass the file instead: "
                f"model.backbone.weights=/path/to/{Path(enum.url).name} "
                "(or model.backbone.weights=null to train from scratch)."
            ) from exc
    else:
        path = Path(weights).expanduser()
        if not path.is_file():
            raise ValueError(f"model.backbone.weights: no such file {str(path)!r} (expected null, "
                             "'imagenet' or a torchvision ResNet state-dict file)")
        state = torch.load(path, map_location="cpu", weights_only=True)
        if isinstance(state, dict) and "state_dict" in state and isinstance(state["state_dict"], dict):
            state = state["state_dict"]
        if not isinstance(state, dict):
            raise ValueError(f"model.backbone.weights: {str(path)!r} does not hold a state dict")
        # Checkpoints saved from DataParallel/DDP prefix every key with "module.".
        state = {k.removeprefix("module."): v for k, v in state.items()}
    own = resnet.state_dict()
    missing = [k for k in own if k.startswith(_KEPT_PREFIXES) and k not in state]
    if missing:
        raise ValueError(f"model.backbone.weights={weights!r} is not a {name} state dict: "
                         f"{len(missing)} missing key(s), e.g. {missing[:3]}")
    kept = {k: v for k, v in state.items() if k.startswith(_KEPT_PREFIXES)}
    bad = [k for k, v in kept.items() if k in own and tuple(v.shape) != tuple(own[k].shape)]
    if bad:
        raise ValueError(f"model.backbone.weights={weights!r}: shape mismatch for {bad[:3]} "
                         f"(is it a {name}?)")
    resnet.load_state_dict(kept, strict=False)


def layer3_blocks_error(name: str, layer3_blocks: Any, key: str = "model.backbone.layer3_blocks") -> str | None:
    """Why ``layer3_blocks`` (the setting ``key``) is not valid for the ResNet ``name`` (None when it is)."""
    if layer3_blocks is None:
        return None
    n_blocks = LAYER3_BLOCKS[name]
    if isinstance(layer3_blocks, bool) or not isinstance(layer3_blocks, int) or not 1 <= layer3_blocks <= n_blocks:
        return (f"{key}={layer3_blocks!r} must be null or an integer from 1 to {n_blocks} "
                f"(the blocks of {name}'s layer3)")
    return None


class ResUNet(nn.Module):
    """ResNet (truncated after layer3) + U-Net style decoder giving the coarse (1/16 or 1/8) and fine (1/4) maps.

    Args:
        name: ``resnet18`` | ``resnet34`` | ``resnet50``.
        weights: None | ``"imagenet"`` | path of a torchvision ResNet state dict.
        coarse_dim, fine_dim: output channels of the two heads.
        with_coarse: False drops the coarse head (single-scale ablation ``no_c2f``): no unused parameter.
        channels_last: run the backbone in channels-last memory format (weights and input).
        decoder: ``light`` | ``reference`` (see the module docstring).
        coarse_stride: 16 | 8 (``layer3`` dilated, see the module docstring).
        coarse_source: ``layer3`` | ``decoder`` (stride 8 only: the decoder's stride-8 map, ``layer3`` not dilated).
        align_corners: of the decoder's up-sampling (the pixel convention, module docstring).
        layer3_blocks: None keeps all of the ResNet's ``layer3`` blocks; ``n`` keeps its first ``n`` (``1`` to their
            number: the first block is the one that changes the width, so any ``n`` keeps the channels).
    """

    def __init__(self, name: str = "resnet18", weights: str | None = None, coarse_dim: int = 128,
                 fine_dim: int = 128, with_coarse: bool = True, channels_last: bool = False, decoder: str = "light",
                 coarse_stride: int = COARSE_STRIDE, coarse_source: str = "layer3", align_corners: bool = False,
                 layer3_blocks: int | None = None):
        super().__init__()
        if coarse_stride not in COARSE_STRIDES:
            raise ValueError(f"model.coarse_stride={coarse_stride} is not one of {COARSE_STRIDES}")
        if coarse_source not in COARSE_SOURCES:
            raise ValueError(f"model.coarse_source={coarse_source!r} is not one of {COARSE_SOURCES}")
        if coarse_source == "decoder" and coarse_stride != 8:
            raise ValueError(f"model.coarse_source=decoder needs model.coarse_stride=8 (got {coarse_stride}): the "
                             "decoder's coarse map is its stride-8 stage")
        if name not in _CHANNELS:
            raise ValueError(f"model.backbone.name={name!r} is not one of {tuple(_CHANNELS)}")
        if decoder not in DECODERS:
            raise ValueError(f"model.decoder={decoder!r} is not one of {DECODERS}")
        if coarse_dim <= 0 or fine_dim <= 0:
            raise ValueError(f"model.backbone coarse_dim={coarse_dim} and fine_dim={fine_dim} must be > 0")
        resnet = torchvision.models.get_model(name, weights=None)
        load_resnet_weights(resnet, name, weights)
        if layer3_blocks is not None:
            problem = layer3_blocks_error(name, layer3_blocks)
            if problem:
                raise ValueError(problem)
            resnet.layer3 = resnet.layer3[: int(layer3_blocks)]  # ImageNet weights, if any, load before the cut
        dilated = coarse_stride == 8 and coarse_source == "layer3"
        if dilated:
            dilate_layer(resnet.layer3)
        self.coarse_stride = int(coarse_stride)
        self.coarse_source = coarse_source
        self.pad_multiple = 8 if dilated else 16  # the input is padded to a multiple of layer3's stride
        c1, c2, c3 = _CHANNELS[name]
        from_decoder = coarse_source == "decoder"
        self.stem = nn.Sequential(resnet.conv1, resnet.bn1, resnet.relu, resnet.maxpool)
        self.layer1, self.layer2, self.layer3 = resnet.layer1, resnet.layer2, resnet.layer3
        self.decoder = decoder
        if decoder == "light":
            self.coarse_head = nn.Conv2d(c2 if from_decoder else c3, coarse_dim, 1) if with_coarse else None
            self.up3 = _ConvBNReLU(c3, c2)
            self.fuse2 = _ConvBNReLU(2 * c2, c2)
            self.up2 = _ConvBNReLU(c2, c1)
            self.fuse1 = _ConvBNReLU(2 * c1, c1)
            self.fine_head = nn.Conv2d(c1, fine_dim, 1)
        else:
            d1, d2 = _REFERENCE_WIDTHS
            self.coarse_head = _ConvBNELU(d2 if from_decoder else c3, coarse_dim, 1) if with_coarse else None
            self.up3 = _ConvBNELU(c3, d2)
            self.fuse2 = _ConvBNELU(c2 + d2, d2)
            self.up2 = _ConvBNELU(d2, d1)
            self.fuse1 = _ConvBNELU(c1 + d1, d1)
            self.fine_head = _ConvBNELU(d1, fine_dim, 1)
        self.coarse_dim = coarse_dim if with_coarse else 0
        self.fine_dim = fine_dim
        self.channels_last = channels_last
        self.align_corners = bool(align_corners)
        if channels_last:
            self.to(memory_format=torch.channels_last)

    def _up(self, x: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
        if x.shape[-2:] == like.shape[-2:]:  # layer3 at stride 8 (coarse_stride 8): nothing to up-sample
            return x
        return F.interpolate(x, size=like.shape[-2:], mode="bilinear", align_corners=self.align_corners)

    def forward(self, image: torch.Tensor) -> dict[str, torch.Tensor]:
        """``image (B, 3, H, W)`` -> ``{"coarse": (B, Cc, hc, wc), "fine": (B, Cf, h4, w4)}``.

        ``h_s = ceil(H / s)``, ``w_s = ceil(W / s)``, ``hc = h_s`` for the coarse stride ``s`` (16 or 8). Raw (not
        normalised) maps; no ``"coarse"`` without the coarse head.
        """
        if image.ndim != 4 or image.shape[1] != 3:
            raise ValueError(f"image must be (B, 3, H, W); got {tuple(image.shape)}")
        h, w = image.shape[-2:]
        cs = self.coarse_stride
        if h < cs or w < cs:
            raise ValueError(f"image is {w}x{h}, smaller than the coarse stride {cs}")
        m = self.pad_multiple
        ph, pw = math.ceil(h / m) * m, math.ceil(w / m) * m
        x = F.pad(image, (0, pw - w, 0, ph - h)) if (ph, pw) != (h, w) else image
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        x1 = self.layer1(self.stem(x))
        x2 = self.layer2(x1)
        x3 = self.layer3(x2)
        if self.decoder == "light":
            y2 = self.fuse2(torch.cat([self._up(self.up3(x3), x2), x2], 1))  # reduce channels, then up-sample
            y = self.fuse1(torch.cat([self._up(self.up2(y2), x1), x1], 1))
        else:
            y2 = self.fuse2(torch.cat([x2, self.up3(self._up(x3, x2))], 1))  # up-sample, then convolve
            y = self.fuse1(torch.cat([x1, self.up2(self._up(y2, x1))], 1))
        fh, fw = math.ceil(h / FINE_STRIDE), math.ceil(w / FINE_STRIDE)
        out = {"fine": self.fine_head(y)[..., :fh, :fw].contiguous()}
        if self.coarse_head is not None:
            ch, cw = math.ceil(h / cs), math.ceil(w / cs)  # padded to 16 at stride 8 (decoder source): crop
            out["coarse"] = self.coarse_head(y2 if self.coarse_source == "decoder" else x3)[..., :ch, :cw].contiguous()
        return out
