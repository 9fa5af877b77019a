"""The texture sources of the embedded dataset: bundled photographs and a bank of seeded procedural textures.

The photographs are files inside the scikit-image wheel (read from ``skimage.data``'s folder directly, so nothing is
ever fetched), disjoint between the train, val and test splits (:data:`SPLIT_PHOTOS`). The procedural textures
(``proc/<split>/<k>``) are a fixed bank per split, each a pure function of its name: coloured value noise with lines,
blobs, checkerboards and dots drawn over it, also disjoint between splits. Every texture is float32 ``(H, W, 3)`` RGB
in [0, 1].
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

__all__ = [
    "SPLIT_PHOTOS",
    "SPLIT_ID",
    "TEXTURE_MODES",
    "PROCEDURAL_BANK_SIZE",
    "procedural_names",
    "procedural_texture",
    "load_photo",
    "load_texture",
]

# Disjoint photographs per split. All are files inside the scikit-image wheel (skimage/data/), not pooch downloads.
SPLIT_PHOTOS: dict[str, tuple[str, ...]] = {
    "train": ("astronaut.png", "coffee.png", "motorcycle_left.png", "brick.png", "grass.png", "camera.png",
              "ihc.png", "retina.jpg", "cell.png"),
    "val": ("rocket.jpg", "gravel.png", "page.png"),
    "test": ("chelsea.png", "coins.png", "hubble_deep_field.jpg", "moon.png"),
}
SPLIT_ID = {"train": 0, "val": 1, "test": 2}  # a split's number in every seed sequence
TEXTURE_MODES = ("photos", "procedural", "mixed")
# Procedural textures per split: a fixed bank (like the photographs), seeded by split and index only, so the three
# splits never share a texture and a build's seed only decides which bank textures a scene uses.
PROCEDURAL_BANK_SIZE = {"train": 64, "val": 12, "test": 12}
_PROC_TAG = 0x7E47  # the procedural bank's own seed-sequence root, apart from every build seed


def procedural_names(split: str) -> tuple[str, ...]:
    """Names ``proc/<split>/<k>`` of a split's procedural texture bank (disjoint between splits)."""
    if split not in PROCEDURAL_BANK_SIZE:
        raise ValueError(f"split must be one of {tuple(PROCEDURAL_BANK_SIZE)}; got {split!r}")
    return tuple(f"proc/{split}/{k:03d}" for k in range(PROCEDURAL_BANK_SIZE[split]))


def _palette(rng: np.random.Generator, t: np.ndarray) -> np.ndarray:
    """Map ``t (H, W)`` in [0, 1] through a random piecewise-linear colour ramp of 3-5 colours -> ``(H, W, 3)``."""
    k = int(rng.integers(3, 6))
    stops = np.sort(np.concatenate([[0.0, 1.0], rng.uniform(0, 1, k - 2)]))
    cols = rng.uniform(0.05, 0.95, (k, 3))
    return np.stack([np.interp(t, stops, cols[:, c]) for c in range(3)], -1).astype(np.float32)


def _value_noise(rng: np.random.Generator, size: int, base: int, octaves: int, persistence: float) -> np.ndarray:
    """Multi-octave value noise ``(size, size)`` in [0, 1]: random grids of ``base * 2^o`` cells, bicubic up."""
    out = np.zeros((size, size), np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        n = min(base * 2**o, size)
        grid = rng.uniform(0, 1, (n, n)).astype(np.float32)
        out += amp * cv2.resize(grid, (size, size), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= persistence
    out /= total
    lo, hi = np.percentile(out, (1, 99))
    return np.clip((out - lo) / max(hi - lo, 1e-6), 0, 1)


@lru_cache(maxsize=128)
def procedural_texture(name: str, size: int = 512) -> np.ndarray:
    """The procedural texture ``proc/<split>/<k>`` as float32 ``(size, size, 3)`` RGB in [0, 1].

    A pure function of the name: a coloured multi-octave value-noise base, then 2-4 layers drawn with OpenCV
    (anti-aliased random lines, filled ellipses, a checkerboard of random cell size and angle blended through a
    noise mask, dots), and a fine noise octave on top so that every region has gradients (SIFT keypoints).
    """
    parts = name.split("/")
    if len(parts) != 3 or parts[0] != "proc" or parts[1] not in PROCEDURAL_BANK_SIZE or not parts[2].isdigit():
        raise ValueError(f"procedural texture name {name!r} is not proc/<train|val|test>/<index>")
    rng = np.random.default_rng(np.random.SeedSequence([_PROC_TAG, SPLIT_ID[parts[1]], int(parts[2])]))
    s = int(size)
    tex = _palette(rng, _value_noise(rng, s, int(rng.integers(2, 6)), int(rng.integers(4, 7)),
                                     rng.uniform(0.45, 0.7)))
    for layer in rng.choice(4, size=int(rng.integers(2, 5)), replace=True):
        over = np.ascontiguousarray(tex.copy())
        if layer == 0:  # lines
            for _ in range(int(rng.integers(8, 40))):
                p0, p1 = rng.uniform(-0.2 * s, 1.2 * s, 2), rng.uniform(-0.2 * s, 1.2 * s, 2)
                cv2.line(over, tuple(int(v) for v in p0), tuple(int(v) for v in p1),
                         tuple(float(c) for c in rng.uniform(0, 1, 3)), int(rng.integers(1, 7)), cv2.LINE_AA)
        elif layer == 1:  # blobs
            for _ in range(int(rng.integers(6, 30))):
                c = tuple(int(v) for v in rng.uniform(0, s, 2))
                ax = tuple(int(v) for v in rng.uniform(0.01 * s, 0.12 * s, 2))
                cv2.ellipse(over, c, ax, float(rng.uniform(0, 180)), 0, 360,
                            tuple(float(v) for v in rng.uniform(0, 1, 3)), -1, cv2.LINE_AA)
        elif layer == 2:  # rotated checkerboard, shown where a low-frequency noise mask is high
            cell, ang = rng.uniform(0.03 * s, 0.15 * s), rng.uniform(0, np.pi)
            ys, xs = np.mgrid[0:s, 0:s].astype(np.float32)
            u = (xs * np.cos(ang) + ys * np.sin(ang)) / cell
            v = (-xs * np.sin(ang) + ys * np.cos(ang)) / cell
            chk = ((np.floor(u) + np.floor(v)) % 2).astype(np.float32)
            c0, c1 = rng.uniform(0, 1, 3).astype(np.float32), rng.uniform(0, 1, 3).astype(np.float32)
            board = c0 + chk[..., None] * (c1 - c0)
            m = (_value_noise(rng, s, 2, 2, 0.5) > rng.uniform(0.3, 0.6)).astype(np.float32)[..., None]
            over = over * (1 - m) + board * m
        else:  # dots
            for _ in range(int(rng.integers(40, 200))):
                c = tuple(int(v) for v in rng.uniform(0, s, 2))
                cv2.circle(over, c, int(rng.integers(1, 6)), tuple(float(v) for v in rng.uniform(0, 1, 3)), -1,
                           cv2.LINE_AA)
        alpha = np.float32(rng.uniform(0.6, 1.0))
        tex = tex * (1 - alpha) + over * alpha
    # fine detail everywhere, in luminance and colour: the flat regions of the layers above would give no keypoints
    # (additive, so that dark regions get it too)
    fine = _value_noise(rng, s, 40, 3, 0.6)[..., None] - 0.5
    tex = tex + np.float32(rng.uniform(0.25, 0.4)) * fine * rng.uniform(0.8, 1.2, 3).astype(np.float32)
    return np.ascontiguousarray(np.clip(tex, 0, 1).astype(np.float32))


def load_texture(name: str) -> np.ndarray:
    """A texture source by name: ``proc/...`` (:func:`procedural_texture`) or a bundled photograph."""
    return procedural_texture(name) if name.startswith("proc/") else load_photo(name)


@lru_cache(maxsize=32)
def load_photo(name: str) -> np.ndarray:
    """A bundled scikit-image photograph as float32 ``(H, W, 3)`` RGB in [0, 1] (grey images replicated)."""
    import skimage.data

    path = Path(skimage.data.data_dir) / name
    if not path.is_file():
        raise ValueError(f"photo {name!r} is not bundled with scikit-image at {path}")
    im = cv2.imread(str(path), cv2.IMREAD_COLOR)  # 3 channels, alpha dropped
    if im is None:
        raise ValueError(f"cannot decode {path}")
    return cv2.cvtColor(im, cv2.COLOR_BGR2RGB).astype(np.float32) / 255.0

