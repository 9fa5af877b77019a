"""HPatches-layout sequences of procedural textures with known homographies, for the benchmark tests: a folder
``<name>/`` with ``1.ppm .. 6.ppm`` and ``H_1_2 .. H_1_6``."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np


def noise_texture(h: int, w: int, seed: int = 0) -> np.ndarray:
    """A uint8 ``(h, w, 3)`` RGB texture of multi-scale noise: SIFT finds blobs at several scales."""
    rng = np.random.default_rng(seed)
    img = np.zeros((h, w, 3), np.float32)
    for s in (4, 16, 64):
        n = rng.random((h // s + 2, w // s + 2, 3)).astype(np.float32)
        img += cv2.resize(n, (w + 2 * s, h + 2 * s), interpolation=cv2.INTER_CUBIC)[s : s + h, s : s + w]
    img = (img - img.min()) / (img.max() - img.min())
    return (img * 255).astype(np.uint8)


def write_sequence(seq_dir: Path, base: np.ndarray, *, homographies: Sequence[np.ndarray] | None = None,
                   gains: Sequence[tuple[float, float]] | None = None) -> Path:
    """Image 1 is ``base``; images 2..6 are ``base`` warped by ``homographies[k - 2]`` (a viewpoint sequence), or
    ``base * gain + offset`` from ``gains[k - 2]`` under the identity (an illumination sequence)."""
    if (homographies is None) == (gains is None) or len(homographies if gains is None else gains) != 5:
        raise ValueError("write_sequence needs five homographies or five (gain, offset) pairs")
    seq_dir.mkdir(parents=True)
    h, w = base.shape[:2]
    cv2.imwrite(str(seq_dir / "1.ppm"), base[..., ::-1])
    for k in range(2, 7):
        if gains is None:
            H = np.asarray(homographies[k - 2], np.float64)
            view = cv2.warpPerspective(base, H, (w, h), flags=cv2.INTER_LINEAR)
        else:
            gain, offset = gains[k - 2]
            H = np.eye(3)
            view = np.clip(base.astype(np.float32) * gain + offset, 0, 255).astype(np.uint8)
        cv2.imwrite(str(seq_dir / f"{k}.ppm"), view[..., ::-1])
        np.savetxt(seq_dir / f"H_1_{k}", H)
    return seq_dir
