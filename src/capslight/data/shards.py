"""Versioned HDF5 shards of posed images and image pairs (layout in ``docs/data-format.md``).

``ShardWriter`` writes ``<path>.tmp`` and renames it to ``<path>`` only when it is closed without error, so
an interrupted build never leaves a half-written shard under the final name. ``ShardReader`` opens its h5py
handle lazily in the process that uses it (and re-opens it after a fork), so a reader can be built in the main
process and pickled into DataLoader workers. Nothing in a shard is a pickle: strings are h5py string datasets,
arrays are datasets, encoded images are raw ``uint8`` datasets holding the bytes as the source had them.

Format 2 stores every numeric dataset chunked with HDF5's fletcher32 checksum, so a flipped byte in an image, a
depth map, K or a pose fails the read (a :class:`ShardError` naming the key) instead of being trusted; format-1
shards (no checksums) are still read. A shard written by a multi-shard build carries ``attrs["manifest"]`` (the
build's manifest, relative to the shard's folder) and ``attrs["fingerprint"]``: a reader refuses the shard while the
manifest is missing while the build's ``.building`` marker is there (an interrupted build), or when the manifest
does not list it with that fingerprint (a leftover of another build). A shard copied out of its build folder (no
manifest and no marker beside it) stands alone: it was written atomically.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import cv2
import h5py
import numpy as np

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "SUPPORTED_VERSIONS",
    "MANIFEST_FORMAT",
    "BUILDING_MARKER",
    "ShardError",
    "validate_intrinsics",
    "validate_pose",
    "validate_pair",
    "validate_keypoints",
    "validate_depth",
    "write_manifest",
    "check_manifest",
    "is_capslight_shard",
    "ShardWriter",
    "ShardReader",
    "rotation_angle_deg",
    "decode_image",
    "encode_image",
]

FORMAT_NAME = "capslight-pose-pairs"
FORMAT_VERSION = 2  # 2: fletcher32 checksums on every numeric dataset; build fingerprint + manifest attributes
SUPPORTED_VERSIONS = (1, 2)
MANIFEST_FORMAT = "capslight-build-manifest"
BUILDING_MARKER = ".building"  # beside a build's manifest while the build runs
_STR = h5py.string_dtype("utf-8")
# Every numeric dataset: chunked (HDF5 filters need chunks) with a fletcher32 checksum verified on each read.
_CHECKED = {"chunks": True, "fletcher32": True}


class ShardError(ValueError):
    """A shard is unreadable, of the wrong version or lacks a valid key; ``shard`` and ``key`` name it."""

    def __init__(self, shard: str | Path, key: str, msg: str):
        self.shard = str(shard)
        self.key = key
        super().__init__(f"{shard}: [{key}] {msg}")


def validate_intrinsics(K: np.ndarray, width: int, height: int) -> str | None:
    """What is wrong with ``K (3, 3)`` for a ``width x height`` image, or ``None`` when it is plausible.

    Refused: non-finite values, a last row other than ``(0, 0, 1)`` or a non-zero ``K[1, 0]`` (not an intrinsics
    matrix), a focal length <= 0, and a principal point more than one image size away from the image centre (e.g.
    the K of a 1024x683 image given for an 8x8 one: the image was resized without scaling K).
    """
    K = np.asarray(K, np.float64)
    if K.shape != (3, 3):
        return f"K must be (3, 3); got shape {K.shape}"
    if not np.isfinite(K).all():
        return "K has non-finite values"
    if int(width) <= 0 or int(height) <= 0:
        return f"image size {width}x{height} is empty"
    if np.abs(K[2] - [0.0, 0.0, 1.0]).max() > 1e-9 or abs(K[1, 0]) > 1e-9:
        return f"K is not an intrinsics matrix (last row {K[2].tolist()}, K[1, 0] = {K[1, 0]})"
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        return f"focal length must be > 0; got fx={K[0, 0]}, fy={K[1, 1]}"
    cx, cy = K[0, 2], K[1, 2]
    if abs(cx - (width - 1) / 2) > width or abs(cy - (height - 1) / 2) > height:
        return (f"principal point ({cx:.1f}, {cy:.1f}) is far outside the {width}x{height} image: K does not "
                "belong to an image of this size (resized without scaling K?)")
    return None


def validate_pose(T_w2c: np.ndarray) -> str | None:
    """What is wrong with a world-to-camera pose ``(4, 4)``, or ``None``: non-finite values, or a rotation block
    that is not orthonormal with determinant +1 (a scaled, sheared or mirrored matrix is no camera pose)."""
    T = np.asarray(T_w2c, np.float64)
    if T.shape != (4, 4):
        return f"pose must be (4, 4); got shape {T.shape}"
    if not np.isfinite(T).all():
        return "non-finite pose"
    R = T[:3, :3]
    if np.abs(R @ R.T - np.eye(3)).max() > 1e-4 or np.linalg.det(R) < 0:
        return "rotation is not orthonormal"
    return None


def validate_pair(image0: int, image1: int, num_images: int, T0: np.ndarray | None = None,
                  T1: np.ndarray | None = None) -> str | None:
    """What is wrong with a pair of image indices (and, given, the two images' world-to-camera poses), or ``None``.

    Refused: an index outside ``[0, num_images)``, an image paired with itself, and two poses with no baseline (the
    camera centres coincide to ``1e-6`` of their distance from the origin: a pure rotation has no epipolar
    geometry, e.g. a photo and its byte-identical copy). Poses that are not finite are left to
    :func:`validate_pose`.
    """
    a, b = int(image0), int(image1)
    if not (0 <= a < num_images and 0 <= b < num_images):
        return f"bad image indices ({a}, {b}) for {num_images} images"
    if a == b:
        return f"a self pair (image {a} with itself)"
    if T0 is None or T1 is None:
        return None
    T0, T1 = np.asarray(T0, np.float64), np.asarray(T1, np.float64)
    if not (np.isfinite(T0).all() and np.isfinite(T1).all()):
        return None
    C = [-T[:3, :3].T @ T[:3, 3] for T in (T0, T1)]
    scale = max(1.0, float(np.mean([np.linalg.norm(c) for c in C])))
    # |t_0to1| = |R1 (C0 - C1)| = |C0 - C1| for rigid poses: the distance between the camera centres.
    if np.linalg.norm(C[0] - C[1]) < 1e-6 * scale:
        return "degenerate baseline (no translation between the views)"
    return None


def validate_keypoints(keypoints: np.ndarray) -> str | None:
    """What is wrong with stored keypoints (``(M, 2)``, finite), or ``None``."""
    kp = np.asarray(keypoints)
    if kp.ndim != 2 or kp.shape[1] != 2:
        return f"keypoints must be (M, 2); got shape {kp.shape}"
    if not np.isfinite(kp).all():
        return f"keypoints have {int((~np.isfinite(kp)).any(1).sum())} non-finite entries of {len(kp)}"
    return None


def validate_depth(depth: np.ndarray, height: int, width: int) -> str | None:
    """What is wrong with a stored depth map of a ``width x height`` image, or ``None``.

    Refused: another shape, and a map without a single positive finite value (all zero, negative or inf): it gives
    no ground truth at all, and an evaluation would score every match of its pairs as wrong.
    """
    d = np.asarray(depth)
    if d.shape != (int(height), int(width)):
        return f"depth shape {d.shape} != image shape {(int(height), int(width))}"
    with np.errstate(invalid="ignore"):
        if not (np.isfinite(d) & (d > 0)).any():
            return "depth has no positive finite value (all zero, negative, inf or NaN)"
    return None


def is_capslight_shard(path: str | Path) -> bool:
    """Whether ``path`` is an HDF5 file carrying the capslight shard format attribute (any version)."""
    try:
        with h5py.File(path, "r") as f:
            return f.attrs.get("format") == FORMAT_NAME
    except (OSError, ValueError):
        return False


def write_manifest(path: str | Path, shards: dict[str, str], **extra: Any) -> Path:
    """Write a build manifest atomically: ``{"format", "shards": {path relative to the manifest: fingerprint}}``.

    Written last by a build: its presence says the build finished; a reader checks every shard against it.
    """
    path = Path(path)
    doc = {"format": MANIFEST_FORMAT, "manifest_version": 1, **extra, "shards": dict(sorted(shards.items()))}
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=2) + "\n")
    os.replace(tmp, path)
    return path


def check_manifest(shard: str | Path, attrs: dict[str, Any]) -> None:
    """Raise :class:`ShardError` unless the build manifest named in ``attrs["manifest"]`` lists this shard.

    Shards without a ``manifest`` attribute (format 1, single-shard writers) pass, and so does a shard whose
    manifest folder has neither the manifest nor the build's :data:`BUILDING_MARKER` (copied out of its build).
    """
    rel = attrs.get("manifest")
    if not rel:
        return
    shard = Path(shard)
    mpath = (shard.parent / str(rel)).resolve()
    how = f"rerun the build that made it (e.g. capslight-data synth out={mpath.parent}) to complete it"
    if not mpath.is_file():
        if not (mpath.parent / BUILDING_MARKER).exists():
            return
        raise ShardError(shard, "attrs/manifest", f"incomplete build: its manifest {mpath} is missing (the build "
                                                  f"was interrupted or is still running); {how}")
    try:
        doc = json.loads(mpath.read_text())
        listed = doc["shards"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ShardError(shard, "attrs/manifest", f"unreadable manifest {mpath} ({e}); {how}") from e
    key = os.path.relpath(shard.resolve(), mpath.parent).replace(os.sep, "/")
    if key not in listed:
        raise ShardError(shard, "attrs/manifest", f"not part of the build recorded in {mpath} (a leftover of "
                                                  f"another build); {how}")
    if listed[key] != attrs.get("fingerprint"):
        raise ShardError(shard, "attrs/fingerprint", f"differs from the one {mpath} lists for it (a stale shard); "
                                                     f"{how}")


def rotation_angle_deg(R: np.ndarray) -> float:
    """Angle in degrees of a rotation matrix ``(3, 3)``.

    ``atan2(|axis vector|, trace - 1)`` rather than ``arccos((trace - 1) / 2)``: the arccos loses half the digits
    near 0 degrees (an angle of 1e-4 rad would come out as ~1e-3 from rounding) and needs clipping.
    """
    R = np.asarray(R, np.float64)[:3, :3]
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return float(np.degrees(np.arctan2(np.linalg.norm(v), np.trace(R) - 1.0)))


def decode_image(data: bytes | np.ndarray) -> np.ndarray | None:
    """Decode JPEG/PNG bytes to uint8 ``(H, W, 3)`` RGB; ``None`` when OpenCV cannot decode them.

    An EXIF orientation tag is ignored, as COLMAP ignores it: the poses and intrinsics of an SfM model (and the
    bytes COLMAP's undistorter copies through, tag included) refer to the pixels as stored."""
    buf = np.frombuffer(data, np.uint8) if isinstance(data, bytes | bytearray) else np.asarray(data, np.uint8)
    if buf.size == 0:
        return None
    bgr = cv2.imdecode(buf, cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
    if bgr is None:
        return None
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def encode_image(image: np.ndarray, fmt: str = "jpeg", quality: int = 95) -> bytes:
    """Encode uint8 ``(H, W, 3)`` RGB as JPEG or PNG bytes."""
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image must be uint8 (H, W, 3); got {image.dtype} {image.shape}")
    bgr = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    if fmt == "jpeg":
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    elif fmt == "png":
        ok, buf = cv2.imencode(".png", bgr, [cv2.IMWRITE_PNG_COMPRESSION, 3])
    else:
        raise ValueError(f"fmt must be jpeg|png; got {fmt!r}")
    if not ok:
        raise ValueError("OpenCV failed to encode the image")
    return buf.tobytes()


def _sniff_format(data: bytes) -> str:
    if data[:3] == b"\xff\xd8\xff":
        return "jpeg"
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return "png"
    return "other"


def _key(j: int) -> str:
    return f"{j:06d}"


class ShardWriter:
    """Write one shard atomically.

    Example::

        with ShardWriter("out/train/000.h5") as w:
            a = w.add_image(jpeg_bytes, K0, T0, name="a.jpg", scene="s", depth=d0, keypoints=kp0)
            b = w.add_image(rgb_array, K1, T1, name="b.png", scene="s")
            w.add_pair(a, b, overlap=0.4)

    Image payloads, depth maps and keypoints go to the file as they are added (memory stays O(one image));
    per-image and per-pair metadata are written on :meth:`close`, which then renames ``<path>.tmp`` to
    ``<path>``.
    Leaving the ``with`` block by an exception deletes the temporary file.
    """

    def __init__(self, path: str | Path, attrs: dict[str, Any] | None = None):
        self.path = Path(path)
        self.tmp_path = self.path.with_name(self.path.name + ".tmp")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._h5 = h5py.File(self.tmp_path, "w")
        self._h5.attrs["format"] = FORMAT_NAME
        self._h5.attrs["format_version"] = FORMAT_VERSION
        for k, v in (attrs or {}).items():
            self._h5.attrs[k] = v
        for g in ("images", "encoded", "depth", "keypoints", "pairs", "scenes"):
            self._h5.create_group(g)
        self._scenes: dict[str, int] = {}
        self._img: dict[str, list] = {k: [] for k in ("name", "scene", "width", "height", "K", "T_w2c", "fmt",
                                                     "has_depth", "has_keypoints")}
        self._pairs: dict[str, list] = {
            k: [] for k in ("image0", "image1", "scene", "rotation_deg", "overlap")
        }
        self._closed = False

    # -- writing -----------------------------------------------------------------------------------
    def _scene_index(self, scene: str) -> int:
        if scene not in self._scenes:
            self._scenes[scene] = len(self._scenes)
        return self._scenes[scene]

    @property
    def num_images(self) -> int:
        return len(self._img["name"])

    @property
    def num_pairs(self) -> int:
        return len(self._pairs["image0"])

    def add_image(
        self,
        image: bytes | np.ndarray,
        K: np.ndarray,
        T_w2c: np.ndarray,
        name: str,
        scene: str,
        depth: np.ndarray | None = None,
        keypoints: np.ndarray | None = None,
        fmt: str = "jpeg",
    ) -> int:
        """Add an image; returns its index.

        Args:
            image: encoded JPEG/PNG bytes (stored as they are) or uint8 ``(H, W, 3)`` RGB (encoded as
                ``fmt``).
            K: ``(3, 3)`` intrinsics of the stored image; T_w2c: ``(4, 4)`` world-to-camera pose.
            depth: optional ``(H, W)`` z-depth along the optical axis, 0 where unknown (stored as float16).
            keypoints: optional ``(M, 2)`` pixel coordinates (the query candidates, e.g. SIFT).
        """
        if self._closed:
            raise ValueError(f"{self.path}: writer is closed")
        if isinstance(image, np.ndarray):
            data = encode_image(image, fmt)
            h, w = image.shape[:2]
        else:
            data = bytes(image)
            dec = decode_image(data)
            if dec is None:
                raise ValueError(f"image {name!r}: bytes are not a decodable JPEG/PNG")
            h, w = dec.shape[:2]
        K = np.asarray(K, np.float64)
        T = np.asarray(T_w2c, np.float64)
        if K.shape != (3, 3) or not np.isfinite(K).all():
            raise ValueError(f"image {name!r}: K must be a finite (3, 3) array; got shape {K.shape}")
        bad_k = validate_intrinsics(K, w, h)
        if bad_k:
            raise ValueError(f"image {name!r}: {bad_k}")
        if T.shape != (4, 4) or not np.isfinite(T).all():
            raise ValueError(f"image {name!r}: T_w2c must be a finite (4, 4) array; got shape {T.shape}")
        if depth is not None:
            depth = np.asarray(depth)
            if depth.shape != (h, w):
                raise ValueError(f"image {name!r}: depth shape {depth.shape} != image shape {(h, w)}")
        if keypoints is not None:
            kp = np.asarray(keypoints, np.float32)
            if kp.ndim != 2 or kp.shape[1] != 2 or not np.isfinite(kp).all():
                raise ValueError(f"image {name!r}: keypoints must be finite (M, 2); got shape {kp.shape}")
        j = self.num_images
        self._h5["encoded"].create_dataset(_key(j), data=np.frombuffer(data, np.uint8), **_CHECKED)
        if depth is not None:
            d16 = np.nan_to_num(depth.astype(np.float32), nan=0.0, posinf=0.0, neginf=0.0).astype(np.float16)
            self._h5["depth"].create_dataset(_key(j), data=d16, compression="gzip", compression_opts=4,
                                             shuffle=True, **_CHECKED)
        if keypoints is not None:
            self._h5["keypoints"].create_dataset(_key(j), data=kp, **_CHECKED)
        self._img["name"].append(name)
        self._img["scene"].append(self._scene_index(scene))
        self._img["width"].append(w)
        self._img["height"].append(h)
        self._img["K"].append(K)
        self._img["T_w2c"].append(T)
        self._img["fmt"].append(_sniff_format(data))
        self._img["has_depth"].append(depth is not None)
        self._img["has_keypoints"].append(keypoints is not None)
        return j

    def add_pair(
        self, image0: int, image1: int, rotation_deg: float | None = None, overlap: float = -1.0
    ) -> int:
        """Add a pair of image indices; ``rotation_deg`` defaults to the angle of the relative rotation.

        ``overlap`` is the co-visible fraction in [0, 1] when known, ``-1`` when unknown.
        """
        n = self.num_images
        if not (0 <= image0 < n and 0 <= image1 < n) or image0 == image1:
            raise ValueError(f"pair ({image0}, {image1}) must name two different images in [0, {n})")
        bad = validate_pair(image0, image1, n, self._img["T_w2c"][image0], self._img["T_w2c"][image1])
        if bad:  # what check and the loader refuse is never written
            raise ValueError(f"pair ({self._img['name'][image0]!r}, {self._img['name'][image1]!r}): {bad}")
        if rotation_deg is None:
            R = self._img["T_w2c"][image1][:3, :3] @ self._img["T_w2c"][image0][:3, :3].T
            rotation_deg = rotation_angle_deg(R)
        self._pairs["image0"].append(image0)
        self._pairs["image1"].append(image1)
        self._pairs["scene"].append(self._img["scene"][image0])
        self._pairs["rotation_deg"].append(float(rotation_deg))
        self._pairs["overlap"].append(float(overlap))
        return self.num_pairs - 1

    # -- finishing ---------------------------------------------------------------------------------
    def close(self) -> Path:
        """Write the metadata, close and rename to the final path. Returns the final path."""
        if self._closed:
            return self.path
        h = self._h5
        im, pr = self._img, self._pairs
        n = self.num_images
        g = h["images"]
        g.create_dataset("name", data=np.array(im["name"], dtype=object), dtype=_STR)
        g.create_dataset("scene", data=np.array(im["scene"], np.int32).reshape(n), **_CHECKED)
        g.create_dataset("width", data=np.array(im["width"], np.int32).reshape(n), **_CHECKED)
        g.create_dataset("height", data=np.array(im["height"], np.int32).reshape(n), **_CHECKED)
        g.create_dataset("K", data=np.array(im["K"], np.float64).reshape(n, 3, 3), **_CHECKED)
        g.create_dataset("T_w2c", data=np.array(im["T_w2c"], np.float64).reshape(n, 4, 4), **_CHECKED)
        g.create_dataset("format", data=np.array(im["fmt"], dtype=object), dtype=_STR)
        g.create_dataset("has_depth", data=np.array(im["has_depth"], bool).reshape(n), **_CHECKED)
        g.create_dataset("has_keypoints", data=np.array(im["has_keypoints"], bool).reshape(n), **_CHECKED)
        p = h["pairs"]
        m = self.num_pairs
        p.create_dataset("image0", data=np.array(pr["image0"], np.int32).reshape(m), **_CHECKED)
        p.create_dataset("image1", data=np.array(pr["image1"], np.int32).reshape(m), **_CHECKED)
        p.create_dataset("scene", data=np.array(pr["scene"], np.int32).reshape(m), **_CHECKED)
        p.create_dataset("rotation_deg", data=np.array(pr["rotation_deg"], np.float64).reshape(m), **_CHECKED)
        p.create_dataset("overlap", data=np.array(pr["overlap"], np.float64).reshape(m), **_CHECKED)
        names = sorted(self._scenes, key=self._scenes.get)
        h["scenes"].create_dataset("name", data=np.array(names, dtype=object), dtype=_STR)
        h.attrs["num_images"] = n
        h.attrs["num_pairs"] = m
        h.close()
        os.replace(self.tmp_path, self.path)
        self._closed = True
        return self.path

    def abort(self) -> None:
        """Close and delete the temporary file (nothing appears under the final path)."""
        if not self._closed:
            try:
                self._h5.close()
            finally:
                self.tmp_path.unlink(missing_ok=True)
                self._closed = True

    def __enter__(self) -> ShardWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


_IMAGE_KEYS = ("name", "scene", "width", "height", "K", "T_w2c", "format", "has_depth", "has_keypoints")
_PAIR_KEYS = ("image0", "image1", "scene", "rotation_deg", "overlap")
_SHAPES = {"images/K": (3, 3), "images/T_w2c": (4, 4)}


class ShardReader:
    """Read a shard; the h5py handle is opened lazily in the process that uses it and is never pickled.

    The constructor opens the file once to check the format attributes, the pair count and that every per-image
    and per-pair array has one entry per image / pair (so a bad shard fails early, in the main process), and
    closes it again before any DataLoader fork. With ``check_build`` (the default) a shard of a multi-shard build
    is refused unless the build's manifest lists it (:func:`check_manifest`); builders pass ``False``.
    """

    def __init__(self, path: str | Path, check_build: bool = True):
        self.path = Path(path)
        self._h5: h5py.File | None = None
        self._pid: int | None = None
        if not self.path.is_file():
            raise ShardError(self.path, "file", "not found")
        f = self._file()
        fmt, ver = f.attrs.get("format"), f.attrs.get("format_version")
        if fmt != FORMAT_NAME:
            self.close()
            raise ShardError(self.path, "attrs/format", f"not a capslight shard (format={fmt!r})")
        if ver is None or int(ver) not in SUPPORTED_VERSIONS:
            self.close()
            raise ShardError(self.path, "attrs/format_version",
                             f"version {ver!r} is not supported (this capslight reads {SUPPORTED_VERSIONS}); "
                             "rebuild the shard with this version's capslight-data")
        self.format_version = int(ver)
        for key in ("images/name", "pairs/image0", "scenes/name", *(f"images/{k}" for k in _IMAGE_KEYS),
                    *(f"pairs/{k}" for k in _PAIR_KEYS)):
            if key not in f:
                self.close()
                raise ShardError(self.path, key, "missing key")
        try:
            self._num_pairs = int(f["pairs/image0"].shape[0])
            self._num_images = int(f["images/name"].shape[0])
            self._scenes = [s.decode() if isinstance(s, bytes) else str(s) for s in f["scenes/name"][()]]
            lengths = {f"images/{k}": f[f"images/{k}"].shape for k in _IMAGE_KEYS}
            lengths.update({f"pairs/{k}": f[f"pairs/{k}"].shape for k in _PAIR_KEYS})
        except KeyError as e:
            self.close()
            raise ShardError(self.path, str(e.args[0]) if e.args else "?", "missing key") from None
        except (OSError, RuntimeError, ValueError) as e:
            self.close()
            raise ShardError(self.path, "scenes/name", f"read failed ({e})") from None
        attrs = dict(f.attrs)
        self.close()
        for key, shape in lengths.items():
            n = self._num_images if key.startswith("images/") else self._num_pairs
            want = _SHAPES.get(key, ())
            if len(shape) < 1 or shape[0] != n or tuple(shape[1:]) != want:
                what = "images/name" if key.startswith("images/") else "pairs/image0"
                raise ShardError(self.path, key, f"shape {tuple(shape)} does not match {what} "
                                                 f"({(n, *want)} expected)")
        if check_build:
            check_manifest(self.path, attrs)

    # -- handle management -------------------------------------------------------------------------
    def _file(self) -> h5py.File:
        pid = os.getpid()
        if self._h5 is None or self._pid != pid:
            # A handle inherited through fork must not be used (HDF5 is not fork-safe): open a fresh one.
            self._h5 = None
            try:
                self._h5 = h5py.File(self.path, "r")
            except OSError as e:
                raise ShardError(self.path, "file", f"cannot open as HDF5 ({e})") from None
            self._pid = pid
        return self._h5

    def close(self) -> None:
        if self._h5 is not None and self._pid == os.getpid():
            self._h5.close()
        self._h5 = None
        self._pid = None

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_h5"] = None
        state["_pid"] = None
        return state

    def __enter__(self) -> ShardReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _read(self, key: str, index: Any = ()) -> Any:
        try:
            return self._file()[key][index]
        except KeyError:
            raise ShardError(self.path, key, "missing key") from None
        except (OSError, RuntimeError, ValueError) as e:
            # Truncated/corrupt files surface here as HDF5 read errors.
            raise ShardError(self.path, key, f"read failed ({e})") from None

    # -- public API -----------------------------------------------------------------------------------
    def __len__(self) -> int:
        return self._num_pairs

    @property
    def num_images(self) -> int:
        return self._num_images

    @property
    def scenes(self) -> list[str]:
        return list(self._scenes)

    @property
    def attrs(self) -> dict[str, Any]:
        return dict(self._file().attrs)

    def fingerprint(self) -> str:
        """The identity of the shard's content: ``attrs["fingerprint"]`` when its build wrote one (converters and
        ``synth``: a hash of the build's input and options, checked against the build's manifest), else
        ``"sha256:<hex>"`` of its per-image, per-pair and scene arrays (names, cameras, pairs) and the shapes of its
        encoded images, depth maps and keypoints: metadata only, no image is decoded."""
        import hashlib

        f = self._file()
        try:
            fp = f.attrs.get("fingerprint")
            if fp:
                return fp.decode() if isinstance(fp, bytes) else str(fp)
            h = hashlib.sha256()
            for group in ("images", "pairs", "scenes", "encoded", "depth", "keypoints"):
                if group not in f:
                    continue
                for name in sorted(f[group]):
                    d = f[group][name]
                    h.update(f"{group}/{name}:{d.dtype}:{d.shape}".encode())
                    if group not in ("images", "pairs", "scenes"):  # only O(images + pairs) values are read
                        continue
                    values = np.asarray(d[()])
                    if values.dtype.kind == "O":  # strings: their bytes (an object array's are pointers)
                        h.update(b"\0".join(v if isinstance(v, bytes) else str(v).encode() for v in values.ravel()))
                    else:
                        h.update(np.ascontiguousarray(values).tobytes())
            return "sha256:" + h.hexdigest()
        except (OSError, RuntimeError, ValueError, KeyError) as e:
            raise ShardError(self.path, "fingerprint", f"read failed ({e})") from None
        finally:
            self.close()

    def _check_pair(self, i: int) -> int:
        if not 0 <= i < self._num_pairs:
            raise IndexError(f"{self.path}: pair index {i} out of range [0, {self._num_pairs})")
        return int(i)

    def _check_image(self, j: int) -> int:
        if not 0 <= j < self._num_images:
            raise IndexError(f"{self.path}: image index {j} out of range [0, {self._num_images})")
        return int(j)

    def pair(self, i: int) -> dict[str, Any]:
        """``{"image0": int, "image1": int, "scene": str, "rotation_deg": float, "overlap": float}``."""
        i = self._check_pair(i)
        s = int(self._read("pairs/scene", i))
        return {
            "image0": int(self._read("pairs/image0", i)),
            "image1": int(self._read("pairs/image1", i)),
            "scene": self._scenes[s] if 0 <= s < len(self._scenes) else str(s),
            "rotation_deg": float(self._read("pairs/rotation_deg", i)),
            "overlap": float(self._read("pairs/overlap", i)),
        }

    def pairs_table(self) -> dict[str, np.ndarray]:
        """All pair metadata as arrays ``(P,)`` (for filtering without reading images)."""
        return {k: self._read(f"pairs/{k}") for k in ("image0", "image1", "scene", "rotation_deg", "overlap")}

    def encoded(self, j: int) -> bytes:
        """The stored JPEG/PNG bytes of image ``j``."""
        j = self._check_image(j)
        return self._read(f"encoded/{_key(j)}").tobytes()

    def image(self, j: int) -> np.ndarray:
        """uint8 ``(H, W, 3)`` RGB of image ``j``."""
        img = decode_image(self.encoded(j))
        if img is None:
            raise ShardError(self.path, f"encoded/{_key(j)}", "image bytes are not decodable")
        return img

    def camera(self, j: int) -> dict[str, Any]:
        """``{"K": (3,3) f64, "T_w2c": (4,4) f64, "width", "height": int, "name": str, "scene": str}``."""
        j = self._check_image(j)
        name = self._read("images/name", j)
        s = int(self._read("images/scene", j))
        return {
            "K": np.asarray(self._read("images/K", j), np.float64),
            "T_w2c": np.asarray(self._read("images/T_w2c", j), np.float64),
            "width": int(self._read("images/width", j)),
            "height": int(self._read("images/height", j)),
            "name": name.decode() if isinstance(name, bytes) else str(name),
            "scene": self._scenes[s] if 0 <= s < len(self._scenes) else str(s),
        }

    def depth(self, j: int) -> np.ndarray | None:
        """float32 ``(H, W)`` depth of image ``j`` (0 where unknown), or ``None`` when the shard has none."""
        j = self._check_image(j)
        if not bool(self._read("images/has_depth", j)):
            return None
        d = self._read(f"depth/{_key(j)}")
        hw = (int(self._read("images/height", j)), int(self._read("images/width", j)))
        if d.shape != hw:
            raise ShardError(self.path, f"depth/{_key(j)}", f"depth shape {d.shape} != image shape {hw}")
        return d.astype(np.float32)

    def keypoints(self, j: int) -> np.ndarray | None:
        """float32 ``(M, 2)`` stored keypoint candidates of image ``j`` (pixels), or ``None``."""
        j = self._check_image(j)
        if not bool(self._read("images/has_keypoints", j)):
            return None
        kp = np.asarray(self._read(f"keypoints/{_key(j)}"), np.float32)
        bad = validate_keypoints(kp)
        if bad:
            raise ShardError(self.path, f"keypoints/{_key(j)}", bad)
        return kp

    def __repr__(self) -> str:
        return f"ShardReader({str(self.path)!r}, pairs={self._num_pairs}, images={self._num_images})"
