"""SuperPoint keypoints (DeTone, Malisiewicz & Rabinovich, CVPRW 2018) from a local weights file.

Used only as a *detector* for evaluation ("SuperPoint + CAPS"): CAPS describes the points. Nothing is ever
downloaded; the caller gives the path of a state dict whose keys are those of the public MagicLeap PyTorch release
(``conv1a.weight`` ... ``convDb.bias``). The network is a VGG-style encoder at 1/8 resolution with two heads:

  * detector ``convPa -> convPb``: 65 logits per 8x8 cell (64 pixel positions + a "no keypoint" dustbin);
    softmax over the 65, drop the dustbin, depth-to-space -> a full-resolution heatmap ``(H, W)``;
  * descriptor ``convDa -> convDb``: 256-d, L2-normalised (returned by the network, unused by capslight).

Coordinates follow ``capslight.geometry``: heatmap pixel (row i, col j) is the point ``(x=j, y=i)``.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from capslight.image import to_gray

__all__ = ["SuperPointNet", "logits_to_heatmap", "heatmap_keypoints", "load_superpoint", "superpoint_keypoints",
           "CELL"]

CELL = 8  # the encoder's stride: one detector cell covers 8x8 pixels


class SuperPointNet(nn.Module):
    """The SuperPoint network; layer names match the MagicLeap release so its state dict loads as is."""

    def __init__(self):
        super().__init__()
        c1, c2, c3, c4, c5, d1 = 64, 64, 128, 128, 256, 256
        self.pool = nn.MaxPool2d(kernel_size=2, stride=2)
        self.conv1a = nn.Conv2d(1, c1, 3, 1, 1)
        self.conv1b = nn.Conv2d(c1, c1, 3, 1, 1)
        self.conv2a = nn.Conv2d(c1, c2, 3, 1, 1)
        self.conv2b = nn.Conv2d(c2, c2, 3, 1, 1)
        self.conv3a = nn.Conv2d(c2, c3, 3, 1, 1)
        self.conv3b = nn.Conv2d(c3, c3, 3, 1, 1)
        self.conv4a = nn.Conv2d(c3, c4, 3, 1, 1)
        self.conv4b = nn.Conv2d(c4, c4, 3, 1, 1)
        self.convPa = nn.Conv2d(c4, c5, 3, 1, 1)
        self.convPb = nn.Conv2d(c5, CELL * CELL + 1, 1, 1, 0)
        self.convDa = nn.Conv2d(c4, c5, 3, 1, 1)
        self.convDb = nn.Conv2d(c5, d1, 1, 1, 0)

    def forward(self, image: torch.Tensor) -> dict[str, torch.Tensor]:
        """``image (B, 1, H, W)`` grey in [0, 1], ``H, W`` multiples of 8 -> ``logits (B, 65, H/8, W/8)`` and
        unit-norm ``descriptors (B, 256, H/8, W/8)``."""
        if image.ndim != 4 or image.shape[1] != 1:
            raise ValueError(f"SuperPoint image must be (B, 1, H, W); got {tuple(image.shape)}")
        if image.shape[-2] % CELL or image.shape[-1] % CELL:
            raise ValueError(f"SuperPoint image H, W must be multiples of {CELL}; got {tuple(image.shape[-2:])}")
        x = F.relu(self.conv1b(F.relu(self.conv1a(image))))
        x = F.relu(self.conv2b(F.relu(self.conv2a(self.pool(x)))))
        x = F.relu(self.conv3b(F.relu(self.conv3a(self.pool(x)))))
        x = F.relu(self.conv4b(F.relu(self.conv4a(self.pool(x)))))
        logits = self.convPb(F.relu(self.convPa(x)))
        desc = F.normalize(self.convDb(F.relu(self.convDa(x))), dim=1)
        return {"logits": logits, "descriptors": desc}


def logits_to_heatmap(logits: torch.Tensor) -> torch.Tensor:
    """Detector logits ``(B, 65, Hc, Wc)`` -> heatmap ``(B, 8 Hc, 8 Wc)`` of keypoint probabilities.

    Channel ``k < 64`` of cell ``(r, c)`` is pixel ``(8 r + k // 8, 8 c + k % 8)`` (row-major within the cell,
    exactly ``pixel_shuffle``'s channel order); channel 64 is the dustbin and is dropped after the softmax.
    """
    if logits.ndim != 4 or logits.shape[1] != CELL * CELL + 1:
        raise ValueError(f"SuperPoint logits must be (B, {CELL * CELL + 1}, Hc, Wc); got {tuple(logits.shape)}")
    prob = logits.softmax(dim=1)[:, :-1]
    return F.pixel_shuffle(prob, CELL)[:, 0]


def heatmap_keypoints(heatmap: torch.Tensor, *, threshold: float = 0.005, nms_radius: int = 4, border: int = 4,
                      max_keypoints: int | None = 2048) -> tuple[np.ndarray, np.ndarray]:
    """Keypoints of a heatmap ``(H, W)``: ``(N, 2)`` float32 xy and ``(N,)`` float32 scores, strongest first.

    A pixel is kept when its score is ``>= threshold``, it lies at least ``border`` px from every side (x in
    ``[border, W - border)``), and it is the maximum of its ``(2 nms_radius + 1)^2`` window (border pixels take
    part in the suppression, as in the reference implementation). Equal maxima within one window are resolved by
    the largest linear index, so no two kept points are within ``nms_radius`` (Chebyshev distance) of each other.
    """
    if heatmap.ndim != 2:
        raise ValueError(f"heatmap must be (H, W); got {tuple(heatmap.shape)}")
    if nms_radius < 0 or border < 0:
        raise ValueError(f"nms_radius={nms_radius} and border={border} must be >= 0")
    heat = heatmap.detach().float()
    h, w = heat.shape
    k = 2 * nms_radius + 1
    pool = lambda t: F.max_pool2d(t[None, None], k, stride=1, padding=nms_radius)[0, 0]  # noqa: E731
    remaining = (heat == pool(heat)) & (heat >= threshold)
    # Exact ties (plateaus) leave several window maxima close together. Among the remaining candidates of a
    # window the one with the largest index wins (two winners cannot see each other); candidates near a winner
    # are dropped and the rest compete again. Without ties this ends after one round.
    idx = torch.arange(1, h * w + 1, dtype=torch.float64, device=heat.device).view(h, w)
    keep = torch.zeros_like(remaining)
    while remaining.any():
        cidx = torch.where(remaining, idx, torch.zeros_like(idx))
        keep |= remaining & (cidx == pool(cidx))
        remaining &= pool(keep.double()) == 0
    if border > 0:
        keep[:border] = False
        keep[max(h - border, 0):] = False
        keep[:, :border] = False
        keep[:, max(w - border, 0):] = False
    ys, xs = keep.nonzero(as_tuple=True)
    scores = heat[ys, xs]
    order = torch.argsort(-scores, stable=True)
    if max_keypoints is not None:
        order = order[:max_keypoints]
    xy = torch.stack([xs[order], ys[order]], dim=1).float()
    return xy.cpu().numpy().astype(np.float32).reshape(-1, 2), scores[order].cpu().numpy().astype(np.float32)


def load_superpoint(path: str | Path, device: str | torch.device = "cpu") -> SuperPointNet:
    """A :class:`SuperPointNet` in eval mode with the state dict of the file ``path`` (``torch.load`` with
    ``weights_only=True``). ``ValueError`` naming the file when it is missing, unreadable, or its keys/shapes are
    not SuperPoint's. Cached per (file, modification time, device)."""
    p = Path(path).expanduser().resolve()
    if not p.is_file():
        raise ValueError(f"SuperPoint weights file not found: {p}")
    st = p.stat()
    return _load_cached(str(p), st.st_mtime_ns, st.st_size, str(torch.device(device)))


@lru_cache(maxsize=4)
def _load_cached(path: str, _mtime_ns: int, _size: int, device: str) -> SuperPointNet:
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # pickle / zip errors of all kinds: report the file, keep the cause
        raise ValueError(f"cannot read SuperPoint weights file {path}: {e}") from e
    if isinstance(state, dict) and isinstance(state.get("state_dict"), dict):
        state = state["state_dict"]
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ValueError(f"SuperPoint weights file {path} does not hold a state dict of tensors")
    state = {k.removeprefix("module."): v for k, v in state.items()}  # saved from nn.DataParallel
    net = SuperPointNet()
    ref = net.state_dict()
    missing = sorted(set(ref) - set(state))
    unexpected = sorted(set(state) - set(ref))
    shapes = [f"{k}: {tuple(state[k].shape)} != {tuple(v.shape)}" for k, v in ref.items()
              if k in state and state[k].shape != v.shape]
    if missing or unexpected or shapes:
        raise ValueError(f"SuperPoint weights file {path} does not match the network: missing keys {missing}, "
                         f"unexpected keys {unexpected}, shape mismatches {shapes}")
    net.load_state_dict(state)
    return net.to(device).eval()


@torch.no_grad()
def superpoint_keypoints(image: np.ndarray, weights: str | Path, max_keypoints: int | None = 2048, *,
                         threshold: float = 0.005, nms_radius: int = 4, border: int = 4,
                         device: str | torch.device | None = None) -> tuple[np.ndarray, np.ndarray]:
    """SuperPoint keypoints of ``image (H, W, 3)`` uint8 RGB (or ``(H, W)`` grey) with the weights file ``weights``.

    Returns ``(N, 2)`` float32 pixel coordinates and ``(N,)`` float32 heatmap scores, strongest first,
    ``N <= max_keypoints``. Images whose sides are not multiples of 8 are zero-padded at the bottom/right and the
    heatmap is cropped back, so every returned point lies inside the image.
    """
    dev = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
    net = load_superpoint(weights, dev)
    gray = to_gray(np.asarray(image))
    h, w = gray.shape
    x = torch.from_numpy(gray).to(dev).float()[None, None] / 255.0
    x = F.pad(x, (0, (-w) % CELL, 0, (-h) % CELL))
    heat = logits_to_heatmap(net(x)["logits"])[0, :h, :w]
    return heatmap_keypoints(heat, threshold=threshold, nms_radius=nms_radius, border=border,
                             max_keypoints=max_keypoints)
