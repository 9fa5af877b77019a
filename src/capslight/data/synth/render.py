"""The ray-caster of the embedded dataset: exact images and depth of a :class:`~capslight.data.synth.scene.Scene`.

Every pixel ray is intersected with every plane (the per-pixel form of the plane-induced homography), the nearest hit
wins (a z-buffer), and the texture is sampled with ``cv2.remap`` from a mip level that matches the pixel's footprint
on the plane. Depth is therefore exact (z along the optical axis, 0 where no plane is hit) and occlusions are right.
Shading is Lambertian with an ambient term; :func:`apply_photometric` adds a view's gain, gamma, tint, blur and noise.
"""

from __future__ import annotations

import cv2
import numpy as np

from capslight.data.synth.scene import Plane, Scene

__all__ = ["render_view", "apply_photometric"]


def _mip_sample(pyr: list[np.ndarray], u: np.ndarray, v: np.ndarray, level: int) -> np.ndarray:
    """Bilinear texture lookup at level-0 texel coordinates ``u, v (h, w)`` (pixel-centre convention) from pyramid
    level ``level``: ``(h, w, 3)``."""
    s = 2.0**level
    tex = pyr[level]
    mu = ((u + 0.5) / s - 0.5).astype(np.float32)
    mv = ((v + 0.5) / s - 0.5).astype(np.float32)
    return cv2.remap(tex, mu, mv, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)


def _plane_hits(p: Plane, C: np.ndarray, rays_w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Depth ``z`` (camera z, since rays have unit z in the camera) and plane coordinates ``(s, t)``, each ``(N,)``,
    of the rays ``rays_w (N, 3)`` (world directions) from the camera centre ``C (3,)``."""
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
    """Ray-cast the scene seen by the camera ``K (3, 3)``, ``T_w2c (4, 4)`` at ``size_hw = (H, W)``.

    ``light``: unit light direction ``(3,)`` in the world (None: the scene's); ``ambient``: the shading's ambient
    share in [0, 1].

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
    """The mip pyramid of a plane's texture: level 0 and up to 5 halvings (while the shorter side is >= 16)."""
    pyr = getattr(p, "_pyr", None)
    if pyr is None:
        pyr = [p.texture]
        while min(pyr[-1].shape[:2]) >= 16 and len(pyr) < 6:
            pyr.append(cv2.pyrDown(pyr[-1]))
        p._pyr = pyr  # cached on the plane: the views of a scene share it
    return pyr


def apply_photometric(rng: np.random.Generator, image: np.ndarray) -> np.ndarray:
    """Per-view gain, gamma, colour tint, blur and sensor noise of a linear float32 ``(H, W, 3)`` image in [0, 1]."""
    gain = rng.uniform(0.6, 1.35)
    gamma = rng.uniform(0.65, 1.5)
    tint = rng.uniform(0.88, 1.12, 3).astype(np.float32)
    out = np.clip(image * gain * tint, 0, 1) ** gamma
    if rng.random() < 0.4:
        out = cv2.GaussianBlur(out, (0, 0), rng.uniform(0.4, 1.2))
    out = out + rng.normal(0, rng.uniform(0.0, 0.02), out.shape).astype(np.float32)
    return np.clip(out, 0, 1)

