"""The embedded default dataset: piecewise-planar scenes textured with scikit-image's bundled photographs.

A scene is a room corner (a floor, a back wall and optionally side walls) with a few boxes on the floor; every
plane is textured with a crop of a real photograph that ships inside the scikit-image wheel (read from
``skimage.data``'s folder directly, so nothing is ever fetched). Views are rendered by exact ray casting: every pixel
ray is intersected with every plane (the per-pixel form of the plane-induced homography), the nearest hit wins (a
z-buffer), and the texture is sampled with ``cv2.remap`` from a mip level that matches the footprint. Depth is
therefore exact (z along the optical axis, 0 where no plane is hit) and occlusions are right.

Per view, illumination (light direction, ambient level), gain, gamma, colour tint, blur and noise change, and the
camera moves around the scene so relative rotations run from a few degrees to ``max_rotation_deg`` (60).
Train, val and test use disjoint photographs. Every shard is a pure function of ``(seed, split, shard index)``,
so an interrupted build resumes by skipping finished shards and still yields the same dataset. A build marks its
folder with ``.building`` while it runs (and holds a lock on ``.lock``: a second build into the folder refuses) and
writes the manifest ``.complete`` (listing every shard with its fingerprint) last; readers refuse the shards of a
folder without it, and a rebuild removes the synth shards it no longer produces.

Generator levers (:class:`SynthOptions`, conf/lever/synth_*.yaml), each off by default so that the default dataset
stays bit-identical: an extra camera roll about the optical axis per view (``max_inplane_deg``: in-plane rotation
between the views of a pair), a per-view focal-length factor (``scale_range``: scale change; poses and intrinsics
stay exact), a per-view exposure factor on the linear radiance before the photometric chain (``exposure_range``:
the global brightness changes of a real exposure or light-level series), procedural textures beside or instead
of the photographs (``textures``: a fixed bank of seeded noise/line/blob/checker textures per split, disjoint
between splits like the photographs) and a cap on the pairs taken from one scene (``max_pairs_per_scene``: more
scenes for the same number of pairs). The levers draw from their own random stream, so turning one on keeps the
scenes and the cameras' positions of the first scene (the exposure alone keeps every scene, camera and pair).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import socket
import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from capslight.data.shards import (
    BUILDING_MARKER,
    FORMAT_VERSION,
    ShardError,
    ShardReader,
    ShardWriter,
    is_capslight_shard,
    rotation_angle_deg,
    write_manifest,
)
from capslight.geometry import relative_pose, warp_depth
from capslight.keypoints.sift import detect_sift

__all__ = [
    "SPLIT_PHOTOS",
    "TEXTURE_MODES",
    "PROCEDURAL_BANK_SIZE",
    "SynthOptions",
    "procedural_names",
    "procedural_texture",
    "load_texture",
    "Plane",
    "Scene",
    "load_photo",
    "sample_scene",
    "sample_camera",
    "render_view",
    "pair_overlap",
    "build_synth_shard",
    "build_synth_dataset",
]

# Disjoint photographs per split. All are files inside the scikit-image wheel (skimage/data/), not pooch downloads.
SPLIT_PHOTOS: dict[str, tuple[str, ...]] = {
    "train": ("astronaut.png", "coffee.png", "motorcycle_left.png", "brick.png", "grass.png", "camera.png",
              "ihc.png", "retina.jpg", "cell.png"),
    "val": ("rocket.jpg", "gravel.png", "page.png"),
    "test": ("chelsea.png", "coins.png", "hubble_deep_field.jpg", "moon.png"),
}
_SPLIT_ID = {"train": 0, "val": 1, "test": 2}
GENERATOR_VERSION = 2
TEXTURE_MODES = ("photos", "procedural", "mixed")
# Procedural textures per split: a fixed bank (like the photographs), seeded by split and index only, so the three
# splits never share a texture and a build's seed only decides which bank textures a scene uses.
PROCEDURAL_BANK_SIZE = {"train": 64, "val": 12, "test": 12}
_PROC_TAG = 0x7E47  # the procedural bank's own seed-sequence root, apart from every build seed
_LEVER_TAG = 1  # the levers' random stream: SeedSequence([seed, split, shard, 1]), apart from the scene stream


@dataclass(frozen=True)
class SynthOptions:
    """Generator levers, each off by default (the default dataset does not change).

    Attributes:
        max_inplane_deg: per view an extra roll about the optical axis, uniform in ``[-v, v]`` degrees (0: none;
            at most 180). The pair filter ``max_rotation_deg`` applies to the viewpoint rotation without this roll,
            the stored ``rotation_deg`` is the full relative rotation (roll included).
        scale_range: ``(lo, hi)`` per-view focal-length factor, log-uniform (``(1, 1)``: none); a pair's scale
            change is the ratio of its two factors.
        exposure_range: ``(lo, hi)`` per-view factor on the linear radiance, log-uniform (``(1, 1)``: none),
            applied before the per-view gain, gamma, tint, blur and noise (and the clipping to [0, 1]): a pair's
            exposure ratio is the ratio of its two factors, on top of the gain's 0.6-1.35.
        textures: ``photos`` (the bundled photographs) | ``procedural`` (the split's procedural bank only) |
            ``mixed`` (each plane: photograph or procedural texture with probability 1/2).
        max_pairs_per_scene: at most this many pairs from one rendered scene (None: all that pass the filters, up
            to 15 for 6 views): fewer pairs per scene means more scenes for the same pair count.
    """

    max_inplane_deg: float = 0.0
    scale_range: tuple[float, float] = (1.0, 1.0)
    exposure_range: tuple[float, float] = (1.0, 1.0)
    textures: str = "photos"
    max_pairs_per_scene: int | None = None

    def __post_init__(self) -> None:
        lo, hi = (float(v) for v in self.scale_range)
        object.__setattr__(self, "scale_range", (lo, hi))
        elo, ehi = (float(v) for v in self.exposure_range)
        object.__setattr__(self, "exposure_range", (elo, ehi))
        errors = []
        if not 0 <= self.max_inplane_deg <= 180:
            errors.append(f"max_inplane_deg={self.max_inplane_deg} must be in [0, 180]")
        if not 0 < lo <= hi:
            errors.append(f"scale_range={[lo, hi]} must be (lo, hi) with 0 < lo <= hi")
        if not 0 < elo <= ehi:
            errors.append(f"exposure_range={[elo, ehi]} must be (lo, hi) with 0 < lo <= hi")
        if self.textures not in TEXTURE_MODES:
            errors.append(f"textures={self.textures!r} is not one of {'|'.join(TEXTURE_MODES)}")
        if self.max_pairs_per_scene is not None and self.max_pairs_per_scene < 1:
            errors.append(f"max_pairs_per_scene={self.max_pairs_per_scene} must be >= 1 or None")
        if errors:
            raise ValueError("synth options: " + "; ".join(errors))

    def changed(self) -> dict:
        """The options that differ from the defaults, JSON-ready (empty for the default generator)."""
        d = SynthOptions()
        out: dict = {}
        if self.max_inplane_deg != d.max_inplane_deg:
            out["max_inplane_deg"] = float(self.max_inplane_deg)
        if self.scale_range != d.scale_range:
            out["scale_range"] = list(self.scale_range)
        if self.exposure_range != d.exposure_range:
            out["exposure_range"] = list(self.exposure_range)
        if self.textures != d.textures:
            out["textures"] = self.textures
        if self.max_pairs_per_scene != d.max_pairs_per_scene:
            out["max_pairs_per_scene"] = int(self.max_pairs_per_scene)
        return out

    def sources(self, split: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """``(photographs, procedural names)`` a split's planes draw from under these options."""
        photos = SPLIT_PHOTOS[split] if self.textures in ("photos", "mixed") else ()
        proc = procedural_names(split) if self.textures in ("procedural", "mixed") else ()
        return photos, proc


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
    rng = np.random.default_rng(np.random.SeedSequence([_PROC_TAG, _SPLIT_ID[parts[1]], int(parts[2])]))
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


@dataclass
class Plane:
    """A textured rectangle ``X = origin + s a + t b`` for ``s, t`` in [0, 1] (``a`` orthogonal to ``b``).

    ``normal`` points to the visible side; ``texture`` is float32 ``(h, w, 3)``; ``reps`` mirrors the texture
    that many times along each axis (large walls).
    """

    origin: np.ndarray
    a: np.ndarray
    b: np.ndarray
    normal: np.ndarray
    texture: np.ndarray
    reps: float = 1.0
    albedo: float = 1.0


@dataclass
class Scene:
    planes: list[Plane]
    room_half: float
    room_height: float
    boxes: list[tuple[np.ndarray, float, float, float]]  # (centre xz, half extent along x', z', yaw) for collisions
    light_world: np.ndarray


def _texture_for(rng: np.random.Generator, photos: tuple[str, ...], aspect: float,
                 procedural: tuple[str, ...] = ()) -> np.ndarray:
    """A random crop of a random photo (or procedural texture) with about the given width/height aspect, randomly
    flipped. With both kinds, each is chosen with probability 1/2 (without ``procedural`` no extra draw is made,
    so the default dataset is unchanged)."""
    if procedural and (not photos or rng.random() < 0.5):
        img = procedural_texture(procedural[rng.integers(len(procedural))])
    else:
        img = load_photo(photos[rng.integers(len(photos))])
    h, w = img.shape[:2]
    aspect = float(np.clip(aspect, 0.5, 2.0))
    frac = rng.uniform(0.45, 1.0)
    ch = int(min(h, w / aspect) * frac)
    cw = int(min(w, ch * aspect))
    ch, cw = max(ch, 16), max(cw, 16)
    y0 = rng.integers(0, h - ch + 1)
    x0 = rng.integers(0, w - cw + 1)
    tex = img[y0 : y0 + ch, x0 : x0 + cw]
    if rng.random() < 0.5:
        tex = tex[:, ::-1]
    # Cap the size: a 320x240 render never needs more than about 512 texels along a side.
    s = 512.0 / max(tex.shape[:2])
    if s < 1:
        tex = cv2.resize(tex, (round(tex.shape[1] * s), round(tex.shape[0] * s)), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(tex)


def _face(centre, normal, right, down, width, height, tex, reps=1.0, albedo=1.0) -> Plane:
    centre, right, down = (np.asarray(v, np.float64) for v in (centre, right, down))
    return Plane(origin=centre - right * width / 2 - down * height / 2, a=right * width, b=down * height,
                 normal=np.asarray(normal, np.float64), texture=tex, reps=reps, albedo=albedo)


def sample_scene(rng: np.random.Generator, photos: tuple[str, ...], procedural: tuple[str, ...] = ()) -> Scene:
    """A room corner (floor, back wall, optional side walls) with 1-3 boxes, all textured (from ``photos`` and
    ``procedural`` texture names, see :func:`_texture_for`)."""
    if not photos and not procedural:
        raise ValueError("sample_scene needs at least one photo or procedural texture name")

    def tex(aspect: float) -> np.ndarray:
        return _texture_for(rng, photos, aspect, procedural)

    L = rng.uniform(5.5, 7.0)  # room half size
    Hr = rng.uniform(3.5, 5.0)
    ex, ey, ez = np.eye(3)
    planes = [
        _face([0, 0, 0], ey, ex, -ez, 2 * L, 2 * L, tex(1.0), reps=rng.uniform(2, 4)),
        _face([0, Hr / 2, -L], ez, ex, -ey, 2 * L, Hr, tex(2 * L / Hr),
              reps=rng.uniform(1.5, 3)),
    ]
    if rng.random() < 0.7:  # left wall, seen from inside: right vector is -z
        planes.append(_face([-L, Hr / 2, 0], ex, -ez, -ey, 2 * L, Hr, tex(2 * L / Hr),
                            reps=rng.uniform(1.5, 3)))
    if rng.random() < 0.7:
        planes.append(_face([L, Hr / 2, 0], -ex, ez, -ey, 2 * L, Hr, tex(2 * L / Hr),
                            reps=rng.uniform(1.5, 3)))
    boxes = []
    for _ in range(int(rng.integers(1, 4))):
        for _try in range(20):
            c = rng.uniform(-2.0, 2.0, 2)
            hx, hz, h = rng.uniform(0.3, 0.9), rng.uniform(0.3, 0.9), rng.uniform(0.4, 1.6)
            if all(np.linalg.norm(c - b[0]) > np.hypot(hx, hz) + np.hypot(b[1], b[2]) for b in boxes):
                break
        else:
            continue
        yaw = rng.uniform(0, 2 * np.pi)
        cy, sy = np.cos(yaw), np.sin(yaw)
        u = np.array([cy, 0, -sy])  # box-local x' axis in the world
        w = np.array([sy, 0, cy])  # box-local z' axis
        base = np.array([c[0], 0.0, c[1]])
        boxes.append((c, hx, hz, yaw))
        for n, half_n, half_r in ((u, hx, hz), (-u, hx, hz), (w, hz, hx), (-w, hz, hx)):
            right = np.cross(-n, ey)  # seen from outside, looking along -n with y up
            width = 2 * half_r
            planes.append(_face(base + n * half_n + ey * h / 2, n, right, -ey, width, h,
                                tex(width / h), albedo=rng.uniform(0.7, 1.1)))
        planes.append(_face(base + ey * h, ey, u, w, 2 * hx, 2 * hz, tex(hx / hz),
                            albedo=rng.uniform(0.7, 1.1)))
    light = np.array([rng.uniform(-1, 1), rng.uniform(0.5, 1.5), rng.uniform(-0.2, 1.0)])
    return Scene(planes=planes, room_half=L, room_height=Hr, boxes=boxes, light_world=light / np.linalg.norm(light))


def _look_at(C: np.ndarray, target: np.ndarray, roll_rad: float) -> np.ndarray:
    """World-to-camera ``(4, 4)`` for an OpenCV camera (x right, y down, z forward) at ``C`` looking at ``target``."""
    f = target - C
    f = f / np.linalg.norm(f)
    r = np.cross(f, [0.0, 1.0, 0.0])
    r = r / np.linalg.norm(r)
    d = np.cross(f, r)
    R_c2w = np.stack([r, d, f], axis=1)
    cr, sr = np.cos(roll_rad), np.sin(roll_rad)
    roll = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
    R_w2c = roll @ R_c2w.T
    T = np.eye(4)
    T[:3, :3] = R_w2c
    T[:3, 3] = -R_w2c @ C
    return T


def sample_camera(
    rng: np.random.Generator,
    scene: Scene,
    size_hw: tuple[int, int],
    near: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """Random intrinsics ``(3, 3)`` and world-to-camera pose ``(4, 4)`` inside the room, looking at the boxes.

    ``near = (centre, target)`` of an earlier view asks for a small perturbation of it (a narrow baseline);
    otherwise the camera is anywhere on a 130-degree arc around the scene. Returns ``(K, T_w2c, (C, target))``.
    """
    h, w = size_hw
    f = rng.uniform(0.7, 1.05) * w
    K = np.array([[f, 0, (w - 1) / 2 + rng.uniform(-4, 4)], [0, f, (h - 1) / 2 + rng.uniform(-4, 4)], [0, 0, 1]])
    for _ in range(200):
        if near is not None:
            C = near[0] + rng.normal(0, 0.35, 3)
            target = near[1] + rng.normal(0, 0.25, 3)
        else:
            target = np.array([rng.uniform(-1.2, 1.2), rng.uniform(0.2, 1.0), rng.uniform(-1.2, 1.2)])
            az = np.radians(rng.uniform(-65, 65))
            el = np.radians(rng.uniform(10, 45))
            r = rng.uniform(3.2, 5.0)
            C = target + r * np.array([np.sin(az) * np.cos(el), np.sin(el), np.cos(az) * np.cos(el)])
        m = 0.4
        if abs(C[0]) > scene.room_half - m or abs(C[2]) > scene.room_half - m or not m < C[1] < scene.room_height - m:
            continue
        if np.linalg.norm(target - C) < 1.5:
            continue
        if any(np.linalg.norm(C[[0, 2]] - c) < np.hypot(hx, hz) + m for c, hx, hz, _ in scene.boxes):
            continue
        return K, _look_at(C, target, np.radians(rng.uniform(-10, 10))), (C, target)
    raise RuntimeError("could not place a camera in the scene")


def roll_and_zoom(K: np.ndarray, T_w2c: np.ndarray, roll_deg: float = 0.0,
                  zoom: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The same camera rolled by ``roll_deg`` about its optical axis and with its focal length times ``zoom``.

    The centre and viewing direction stay; the image rotates about the principal point (positive: the scene turns
    clockwise in the image, the camera's x axis towards its y axis) and scales by ``zoom`` about it. Returns
    ``(K', T_w2c')``, exact (the renderer ray-casts with them).
    """
    a = np.radians(roll_deg)
    ca, sa = np.cos(a), np.sin(a)
    Rz = np.array([[ca, -sa, 0.0], [sa, ca, 0.0], [0.0, 0.0, 1.0]])
    T = np.asarray(T_w2c, np.float64).copy()
    T[:3, :3] = Rz @ T[:3, :3]
    T[:3, 3] = Rz @ T[:3, 3]  # the centre -R^T t is unchanged
    K = np.asarray(K, np.float64).copy()
    K[0, 0] *= zoom
    K[1, 1] *= zoom
    return K, T


def _mip_sample(pyr: list[np.ndarray], u: np.ndarray, v: np.ndarray, level: int) -> np.ndarray:
    """Bilinear texture lookup at texel coordinates (pixel-centre convention) of level 0, from pyramid level."""
    s = 2.0**level
    tex = pyr[level]
    mu = ((u + 0.5) / s - 0.5).astype(np.float32)
    mv = ((v + 0.5) / s - 0.5).astype(np.float32)
    return cv2.remap(tex, mu, mv, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)


def _plane_hits(p: Plane, C: np.ndarray, rays_w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Depth ``z`` (camera z, since rays have unit z in the camera) and plane coordinates ``(s, t)`` of rays."""
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (p.normal @ (p.origin - C)) / (rays_w @ p.normal)
    d = C - p.origin
    s = (d @ p.a + z * (rays_w @ p.a)) / (p.a @ p.a)
    t = (d @ p.b + z * (rays_w @ p.b)) / (p.b @ p.b)
    return z, s, t


def render_view(
    scene: Scene,
    K: np.ndarray,
    T_w2c: np.ndarray,
    size_hw: tuple[int, int],
    light: np.ndarray | None = None,
    ambient: float = 0.5,
) -> tuple[np.ndarray, np.ndarray]:
    """Ray-cast the scene.

    Returns:
        ``(image, depth)``: float32 ``(H, W, 3)`` linear RGB in [0, 1] (before any photometric change) and
        float32 ``(H, W)`` z-depth, 0 where no plane is hit.
    """
    h, w = size_hw
    R, t = T_w2c[:3, :3], T_w2c[:3, 3]
    C = -R.T @ t
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    # World directions of the camera rays with unit camera z: R^T K^-1 [x, y, 1]^T. Written as a sum of
    # broadcast rows because a (HW, 3) @ (3, 3) matmul is needlessly slow in numpy.
    M = np.linalg.inv(K).T @ R  # rows: contributions of x, y and 1
    rays_w = xs.reshape(-1, 1) * M[0] + ys.reshape(-1, 1) * M[1] + M[2]
    rays_dx = rays_w + M[0]  # the neighbouring pixel's ray, for the texel footprint
    light = scene.light_world if light is None else light
    depth = np.full(h * w, np.inf)
    owner = np.full(h * w, -1, np.int32)
    for k, p in enumerate(scene.planes):
        if p.normal @ (C - p.origin) <= 1e-9:  # back face: the plane is seen from behind (single-sided walls)
            continue
        z, s, tt = _plane_hits(p, C, rays_w)
        hit = (z > 1e-3) & (s >= 0) & (s <= 1) & (tt >= 0) & (tt <= 1) & (z < depth)
        depth[hit] = z[hit]
        owner[hit] = k
    image = np.full((h * w, 3), 0.25, np.float32)  # background (outside the room), depth 0
    for k in np.unique(owner[owner >= 0]):
        p = scene.planes[k]
        idx = np.flatnonzero(owner == k)
        _, s, tt = _plane_hits(p, C, rays_w[idx])
        th, tw = p.texture.shape[:2]
        u = s * tw * p.reps - 0.5
        v = tt * th * p.reps - 0.5
        # Mip level from the median texel footprint of one pixel on this plane (avoids aliasing far away).
        sub = idx[:: max(1, idx.size // 256)]
        _, s2, t2 = _plane_hits(p, C, rays_dx[sub])
        _, s1, t1 = _plane_hits(p, C, rays_w[sub])
        foot = float(np.median(np.hypot((s2 - s1) * tw * p.reps, (t2 - t1) * th * p.reps)))
        pyr = _pyramid(p)
        level = int(np.clip(np.floor(np.log2(max(foot, 1e-6))), 0, len(pyr) - 1))
        # remap wants 2D maps under 32767 columns: lay the owned pixels out in rows of 1024.
        m = u.size
        rows = -(-m // 1024)
        U = np.zeros(rows * 1024)
        V = np.zeros(rows * 1024)
        U[:m], V[:m] = u, v
        col = _mip_sample(pyr, U.reshape(rows, 1024), V.reshape(rows, 1024), level).reshape(-1, 3)[:m]
        shade = p.albedo * (ambient + (1 - ambient) * max(0.0, float(p.normal @ light)))
        image[idx] = col * shade
    depth = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32).reshape(h, w)
    return np.clip(image.reshape(h, w, 3), 0, 1), depth


def _pyramid(p: Plane) -> list[np.ndarray]:
    pyr = getattr(p, "_pyr", None)
    if pyr is None:
        pyr = [p.texture]
        while min(pyr[-1].shape[:2]) >= 16 and len(pyr) < 6:
            pyr.append(cv2.pyrDown(pyr[-1]))
        p._pyr = pyr  # cached on the plane: the views of a scene share it
    return pyr


def _photometric(rng: np.random.Generator, image: np.ndarray) -> np.ndarray:
    """Per-view gain, gamma, colour tint, blur and sensor noise of a linear float image in [0, 1]."""
    gain = rng.uniform(0.6, 1.35)
    gamma = rng.uniform(0.65, 1.5)
    tint = rng.uniform(0.88, 1.12, 3).astype(np.float32)
    out = np.clip(image * gain * tint, 0, 1) ** gamma
    if rng.random() < 0.4:
        out = cv2.GaussianBlur(out, (0, 0), rng.uniform(0.4, 1.2))
    out = out + rng.normal(0, rng.uniform(0.0, 0.02), out.shape).astype(np.float32)
    return np.clip(out, 0, 1)


def pair_overlap(depth0, K0, T0, depth1, K1, T1, stride: int = 4, rel_tol: float = 0.02) -> float:
    """Fraction of depth-valid pixels of view 0 (on a ``stride`` grid) that are visible in view 1.

    :func:`capslight.geometry.warp_depth` with nearest-pixel depth and the occlusion tolerance ``rel_tol``
    (0.02: the synthetic depth is exact, so only what is really hidden counts as occluded).
    """
    h, w = depth0.shape
    ys, xs = np.mgrid[0:h:stride, 0:w:stride]
    ok = depth0[ys, xs] > 0
    if not ok.any():
        return 0.0
    xy = np.stack([xs[ok], ys[ok]], -1).astype(np.float64)
    _, vis = warp_depth(xy, depth0, K0, K1, relative_pose(T0, T1), depth1, rel_tol=rel_tol,
                        interpolation="nearest", tol_relative_to="warped")
    return float(vis.mean())


def build_synth_shard(
    path: Path,
    split: str,
    num_pairs: int,
    seed: int,
    shard_index: int,
    image_size: tuple[int, int] = (240, 320),
    views_per_scene: int = 6,
    max_rotation_deg: float = 60.0,
    min_overlap: float = 0.2,
    num_keypoints: int = 1024,
    photometric: bool = True,
    on_pair: Callable[[], None] | None = None,
    extra_attrs: dict | None = None,
    options: SynthOptions | None = None,
) -> dict:
    """Render scenes until ``num_pairs`` pairs are collected and write them to one shard. Returns stats.

    ``on_pair`` is called after each pair is written (progress reporting); ``extra_attrs`` are added to the
    shard's attributes (the build's fingerprint and manifest); ``options``: the generator levers
    (:class:`SynthOptions`; None: all off). Non-default options are recorded in the attribute
    ``generator_options`` (JSON), the texture pool in ``photos`` and ``procedural_textures``.
    """
    if split not in SPLIT_PHOTOS:
        raise ValueError(f"split must be one of {tuple(SPLIT_PHOTOS)}; got {split!r}")
    opts = options or SynthOptions()
    photos, procedural = opts.sources(split)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), _SPLIT_ID[split], int(shard_index)]))
    lever_rng = np.random.default_rng(np.random.SeedSequence([int(seed), _SPLIT_ID[split], int(shard_index),
                                                              _LEVER_TAG]))
    roll_on = opts.max_inplane_deg > 0
    zoom_on = opts.scale_range != (1.0, 1.0)
    expose_on = opts.exposure_range != (1.0, 1.0)
    attrs = {"source": "capslight-synth", "generator_version": GENERATOR_VERSION, "split": split,
             "seed": int(seed), "shard_index": int(shard_index), "photos": json.dumps(photos),
             "image_size": json.dumps([int(v) for v in image_size]), "photometric": bool(photometric),
             "num_keypoints": int(num_keypoints), **(extra_attrs or {})}
    if opts.changed():  # only then: the default shards keep their attributes bit for bit
        attrs["generator_options"] = json.dumps(opts.changed(), sort_keys=True)
        attrs["procedural_textures"] = json.dumps(procedural)
    rots: list[float] = []
    n_scenes = 0
    with ShardWriter(path, attrs=attrs) as wr:
        while wr.num_pairs < num_pairs:
            scene = sample_scene(rng, photos, procedural)
            n_scenes += 1
            ambient = rng.uniform(0.35, 0.65)
            views, placed = [], []
            for v in range(views_per_scene):
                # About a third of the views are near an earlier one, so narrow baselines are common too.
                near = placed[rng.integers(len(placed))] if v and rng.random() < 0.35 else None
                K, T, where = sample_camera(rng, scene, image_size, near=near)
                placed.append(where)
                T_view = T  # the pose before the in-plane roll: the pair filter's viewpoint rotation
                if roll_on or zoom_on:
                    roll = lever_rng.uniform(-opts.max_inplane_deg, opts.max_inplane_deg) if roll_on else 0.0
                    lo, hi = opts.scale_range
                    zoom = float(np.exp(lever_rng.uniform(np.log(lo), np.log(hi)))) if zoom_on else 1.0
                    K, T = roll_and_zoom(K, T, roll, zoom)
                # Drawn after the roll and zoom, from the levers' stream: turning it on changes no scene, camera
                # or pair, only the views' brightness (the default build draws nothing here, so it stays the same).
                exposure = (np.float32(np.exp(lever_rng.uniform(*np.log(opts.exposure_range)))) if expose_on
                            else None)
                if photometric:
                    lv = scene.light_world + rng.normal(0, 0.5, 3)
                    lv = lv / max(np.linalg.norm(lv), 1e-9)
                    lin, depth = render_view(scene, K, T, image_size, light=lv, ambient=rng.uniform(0.3, 0.7))
                    img = _photometric(rng, lin if exposure is None else lin * exposure)
                else:
                    img, depth = render_view(scene, K, T, image_size, ambient=ambient)
                    if exposure is not None:
                        img = np.clip(img * exposure, 0, 1)
                views.append((K, T, (img * 255 + 0.5).astype(np.uint8), depth, T_view))
            # Candidate pairs of this scene, shuffled so that truncation at the quota is not biased.
            cands = []
            for i, j in itertools.combinations(range(views_per_scene), 2):
                Ki, Ti, _, di, Vi = views[i]
                Kj, Tj, _, dj, Vj = views[j]
                rot = rotation_angle_deg(Tj[:3, :3] @ Ti[:3, :3].T)  # stored: the full rotation, roll included
                if (rotation_angle_deg(Vj[:3, :3] @ Vi[:3, :3].T) if roll_on else rot) > max_rotation_deg:
                    continue
                ov = min(pair_overlap(di, Ki, Ti, dj, Kj, Tj), pair_overlap(dj, Kj, Tj, di, Ki, Ti))
                if ov >= min_overlap:
                    cands.append((i, j, rot, ov))
            rng.shuffle(cands)
            if opts.max_pairs_per_scene is not None:
                cands = cands[: opts.max_pairs_per_scene]
            index: dict[int, int] = {}
            for i, j, rot, ov in cands:
                if wr.num_pairs >= num_pairs:
                    break
                for v in (i, j):
                    if v not in index:
                        K, T, img, depth, _ = views[v]
                        index[v] = wr.add_image(img, K, T, name=f"s{n_scenes:04d}_v{v}.jpg",
                                                scene=f"{split}_{shard_index:03d}_{n_scenes:04d}", depth=depth,
                                                keypoints=detect_sift(img, num_keypoints), fmt="jpeg")
                if rng.random() < 0.5:  # both orders: the network sees each view as query image
                    i, j = j, i
                wr.add_pair(index[i], index[j], rotation_deg=rot, overlap=ov)
                rots.append(rot)
                if on_pair is not None:
                    on_pair()
        n_images = wr.num_images
    return {"pairs": len(rots), "images": n_images, "scenes": n_scenes, "rotation_deg": rots}


def build_synth_dataset(
    out: str | Path,
    pairs: int = 1000,
    seed: int = 0,
    image_size: tuple[int, int] = (240, 320),
    splits: dict[str, int] | tuple[str, ...] | None = None,
    pairs_per_shard: int = 250,
    num_keypoints: int = 1024,
    photometric: bool = True,
    workers: int = 1,
    progress: bool = True,
    options: SynthOptions | None = None,
) -> dict:
    """Build ``out/{train,val,test}/*.h5`` and the manifest ``out/.complete``.

    Finished shards of an earlier run with the same fingerprint are kept; synth shards under ``out/<split>/`` that
    this build does not produce (e.g. of a larger earlier build) are removed, other files are never touched.

    Args:
        out: output folder.
        pairs: train pairs; val and test get ``max(pairs // 10, 8)`` each unless ``splits`` gives counts.
        splits: ``{"train": n, "val": n, "test": n}`` pair counts, or a tuple of split names (default counts).
        workers: shards rendered in parallel processes.
        options: the generator levers (:class:`SynthOptions`; None: all off, the default dataset).

    Returns:
        A summary dict (also written to ``out/.complete`` as JSON).
    """
    from tqdm.auto import tqdm

    out = Path(out)
    if splits is None:
        splits = ("train", "val", "test")
    if not isinstance(splits, dict):
        small = max(pairs // 10, 8)
        splits = {s: (pairs if s == "train" else small) for s in splits}
    for s, n in splits.items():
        if s not in SPLIT_PHOTOS:
            raise ValueError(f"splits: unknown split {s!r} (known: {tuple(SPLIT_PHOTOS)})")
        if int(n) <= 0:
            raise ValueError(f"splits: {s} needs a positive pair count; got {n}")
    if pairs_per_shard <= 0:
        raise ValueError(f"pairs_per_shard must be > 0; got {pairs_per_shard}")
    if len(image_size) != 2 or min(int(v) for v in image_size) < _MIN_SIZE:
        raise ValueError(f"image_size (height, width) must both be >= {_MIN_SIZE}; got {tuple(image_size)}")
    if num_keypoints < 0:
        raise ValueError(f"num_keypoints must be >= 0; got {num_keypoints}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1; got {workers}")
    h, w = (int(v) for v in image_size)
    opts = options or SynthOptions()
    if out.exists() and not out.is_dir():
        raise ValueError(f"out={out} exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    with _build_lock(out):
        (out / ".complete").unlink(missing_ok=True)
        (out / BUILDING_MARKER).write_text("capslight-data synth is building this folder (or was killed)\n")
        jobs = []
        for split, n in splits.items():
            n_shards = -(-int(n) // pairs_per_shard)
            for k in range(n_shards):
                quota = min(pairs_per_shard, int(n) - k * pairs_per_shard)
                jobs.append((out / split / f"{split}_{k:03d}.h5", split, quota, seed, k, (h, w), num_keypoints,
                             photometric, opts))
        t0 = time.perf_counter()
        todo, skipped = [], 0
        for job in jobs:
            if job[0].is_file() and _shard_matches(job):
                skipped += 1
            else:
                todo.append(job)
        bar = tqdm(total=sum(j[2] for j in todo), unit="pair", desc=f"synth -> {out}", disable=not progress)
        if workers > 1 and len(todo) > 1:
            import multiprocessing as mp
            import queue

            ctx = mp.get_context("spawn")
            with ctx.Manager() as manager, ctx.Pool(min(workers, len(todo))) as pool:
                q = manager.Queue()
                results = [pool.apply_async(_run_job, (job, q)) for job in todo]
                while not all(r.ready() for r in results):
                    try:
                        bar.update(q.get(timeout=0.5))
                    except queue.Empty:
                        pass
                for r in results:
                    r.get()  # re-raise a worker's exception here
                while not q.empty():
                    bar.update(q.get())
        else:
            for job in todo:
                _run_job(job, None, lambda: bar.update(1))
        bar.close()
        removed = _remove_stale(out, {job[0] for job in jobs})
        summary = _summarise(out, splits, [job[0] for job in jobs], opts)
        summary.update(seed=seed, image_size=[h, w], seconds=round(time.perf_counter() - t0, 1),
                       shards_skipped=skipped, shards_removed=removed, generator_version=GENERATOR_VERSION)
        if opts.changed():
            summary["generator_options"] = opts.changed()
        write_manifest(out / ".complete", {f"{j[1]}/{j[0].name}": _job_fingerprint(j) for j in jobs}, **summary)
        (out / BUILDING_MARKER).unlink(missing_ok=True)
        return summary


LOCK_FILE = ".lock"  # in the output folder; held (flock) by the build that writes the folder


@contextmanager
def _build_lock(out: Path):
    """Hold an exclusive lock on ``out`` for one build; a second build into it refuses, naming the holder.

    Two builds into one folder would write, skip and remove each other's shards, and the last manifest written need
    not match the shards left (HDF5's own file locking, which may be off, does not cover that). ``flock`` is released
    by the kernel when the holder exits, however it ends (SIGKILL included), so a killed build leaves no stale lock;
    the lock file itself stays (removing it would let a third build lock a new file while a second holds the old).
    """
    import fcntl

    path = out / LOCK_FILE
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        holder = os.read(fd, 512).decode(errors="replace").strip() or "a process that has not yet said who it is"
        os.close(fd)
        raise ValueError(f"out={out} is being built by another capslight-data synth ({holder}; lock {path}); wait "
                         "for it to finish or build into another folder") from None
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()}, since {time.strftime('%Y-%m-%d %H:%M:%S')}"
                      .encode(), 0)
        yield
    finally:
        os.close(fd)


_MIN_SIZE = 32  # smaller renders have too few pixels for the overlap test and SIFT to give pairs


def _job_fingerprint(job) -> str:
    """sha256 of everything a synth shard is a pure function of (its content is determined by these)."""
    _, split, quota, seed, k, hw, nkp, photometric, opts = job
    doc = {"generator_version": GENERATOR_VERSION, "format_version": FORMAT_VERSION, "split": split,
           "pairs": int(quota), "seed": int(seed), "shard_index": int(k), "image_size": [int(v) for v in hw],
           "num_keypoints": int(nkp), "photometric": bool(photometric), "photos": list(SPLIT_PHOTOS[split])}
    if opts.changed():  # only then: the default build keeps its fingerprints (its finished shards stay valid)
        doc["options"] = opts.changed()
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def _run_job(job, q=None, on_pair=None) -> dict:
    path, split, quota, seed, k, hw, nkp, photometric, opts = job
    if q is not None:
        on_pair = lambda: q.put(1)  # noqa: E731 - progress from a pool worker
    return build_synth_shard(path, split, quota, seed, k, image_size=hw, num_keypoints=nkp, photometric=photometric,
                             on_pair=on_pair, options=opts,
                             extra_attrs={"fingerprint": _job_fingerprint(job), "manifest": "../.complete"})


def _shard_matches(job) -> bool:
    """A finished shard of an earlier run with the same fingerprint (the atomic rename makes it complete)."""
    try:
        r = ShardReader(job[0], check_build=False)
    except ShardError:
        return False
    try:
        return r.attrs.get("fingerprint") == _job_fingerprint(job)
    finally:
        r.close()


def _remove_stale(out: Path, keep: set[Path]) -> int:
    """Delete the synth shards under ``out/<split>/`` that this build does not produce; returns how many.

    Only files that are capslight shards written by synth (format and ``source`` attributes) are removed.
    """
    removed = 0
    for split in SPLIT_PHOTOS:
        for p in sorted((out / split).glob("*.h5")):
            if p in keep or not is_capslight_shard(p):
                continue
            try:
                r = ShardReader(p, check_build=False)
                ours = r.attrs.get("source") == "capslight-synth"
                r.close()
            except ShardError:
                ours = False
            if ours:
                p.unlink()
                removed += 1
    return removed


def _summarise(out: Path, splits: dict[str, int], shards: list[Path], opts: SynthOptions) -> dict:
    res: dict = {"splits": {}}
    for split in splits:
        n_p = n_i = 0
        rots = []
        for p in sorted(q for q in shards if q.parent.name == split):
            r = ShardReader(p, check_build=False)
            n_p += len(r)
            n_i += r.num_images
            rots.append(r.pairs_table()["rotation_deg"])
            r.close()
        rot = np.concatenate(rots) if rots else np.zeros(0)
        res["splits"][split] = {
            "pairs": n_p, "images": n_i, "shards": len(rots),
            "rotation_deg": {"min": float(rot.min()) if rot.size else None,
                             "median": float(np.median(rot)) if rot.size else None,
                             "max": float(rot.max()) if rot.size else None},
            "photos": list(opts.sources(split)[0]),
        }
        if opts.textures != "photos":
            res["splits"][split]["procedural_textures"] = len(opts.sources(split)[1])
    return res
