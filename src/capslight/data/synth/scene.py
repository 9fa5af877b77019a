"""Scenes and cameras of the embedded dataset: textured room corners with boxes, and cameras placed inside them.

A scene (:func:`sample_scene`) is a room corner (a floor, a back wall and optionally side walls) with one to three
boxes on the floor; every plane is textured with a random crop of a photograph or procedural texture
(:mod:`capslight.data.synth.textures`). Cameras (:func:`sample_camera`) are OpenCV pinhole cameras (x right, y down,
z forward) inside the room looking at the boxes, on a 130-degree arc around them or near an earlier view;
:func:`roll_and_zoom` turns one about its optical axis and scales its focal length. Poses are world-to-camera
``(4, 4)``, intrinsics ``(3, 3)``; world y points up, the floor is ``y = 0``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from capslight.data.synth.textures import load_photo, procedural_texture

__all__ = ["Plane", "Scene", "sample_scene", "sample_camera", "roll_and_zoom"]


@dataclass
class Plane:
    """A textured rectangle ``X = origin + s a + t b`` for ``s, t`` in [0, 1] (``a`` orthogonal to ``b``).

    ``origin``, ``a``, ``b`` and ``normal`` are world vectors ``(3,)``; ``normal`` points to the visible side;
    ``texture`` is float32 ``(h, w, 3)``; ``reps`` mirrors the texture that many times along each axis (large
    walls); ``albedo`` scales the shading.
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
    """The planes of one room with what camera placement and lighting need.

    ``room_half``: the room spans ``[-room_half, room_half]`` in x and z; ``room_height``: its height (y);
    ``light_world``: unit light direction ``(3,)`` in the world.
    """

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

