"""``capslight-extract``: hloc-compatible ``features.h5`` and ``matches.h5`` so hloc / COLMAP users can drop CAPS in.

features.h5: one group per image, named by its path relative to the image folder (``/`` makes nested groups, as
hloc's ``extract_features`` does), with ``keypoints (N, 2)`` float32 (pixel centres at integers, hloc's
convention; hloc adds 0.5 when importing into COLMAP) with the attribute ``uncertainty`` (hloc's: the detection
noise, 1 px, times the mean factor from the extracted image to the stored one), ``descriptors (D, N)``,
``scores (N,)``, ``image_size (2,)`` = (W, H), and ``scales (N,)`` / ``oris (N,)`` where the method's features
carry them (SIFT, RootSIFT and ORB at their own keypoints; hloc's AdaLAM matcher reads them): as hloc writes
them, the scale is OpenCV's ``size / 2`` in the stored image's pixels (times the resize factor, as hloc scales
it) and the orientation is in degrees, COLMAP's convention (``atan2(dy, dx)`` in image axes).
The default method is RootSIFT (``method=``); ``capslight-extract --help`` lists the keys.

Rows that repeat a location with the same descriptor are written once (:func:`unique_rows`): OpenCV's SIFT
reports a location once per dominant orientation, so an orientation-free descriptor (CAPS, DISK, ALIKED, ...) at
SIFT keypoints would give identical rows whose ties a matcher breaks at random. SIFT's own descriptors differ per
orientation, so SIFT keeps all its keypoints, as hloc's and COLMAP's SIFT do.

matches.h5: one group per pair named by hloc's ``names_to_pair``: each name with ``/`` replaced by ``-``,
joined by the separator. Current hloc writes ``/`` (nested groups) and its ``find_pair`` also accepts the older
``_`` (``names_to_pair_old``) and either order; ``pair_separator=`` picks one. Each group holds ``matches0 (N0,)``
int32 (index into image 1's keypoints, -1 when unmatched) and ``matching_scores0 (N0,)`` float32.
``matcher=caps_soft`` (method caps): CAPS's soft matches with their sigma (:mod:`capslight.features.soft_matching`);
features.h5 is unchanged, so each predicted point is snapped to image 1's nearest keypoint within ``snap_px``
(others dropped, each keypoint matched once, by the lowest sigma), ``matching_scores0`` is ``1 / (1 + sigma)`` and
the group also holds ``sigma0 (N0,)`` float32 (pixels of image 1; NaN when unmatched).

``frame_rotations=`` / ``frame_scales=`` (method caps, with ``pairs=``) match each pair with the test-time frame
search (:mod:`capslight.features.frames`; not the paper's): for photos that roll or zoom between views. The
search's per-frame descriptors are not written (hloc does not read them), so only matches.h5 has its result.

Into existing files: the outputs are checked before any image is read (a folder, a non-HDF5 file, ``output``
equal to ``matches`` are refused). An image ``features.h5`` holds already is kept when this export's features of
it are the same, and the export is refused, naming the image and what differs, when they are not (the file's
matches index its keypoints). Exports into one file take turns (a lock file ``<name>.lock`` beside it while one
writes), so each adds its images to the other's. An image too small for the method's network (CAPS: shorter than
its coarse stride) is written with no keypoints and listed, as COLMAP keeps a featureless image. A self pair in
the pairs list is refused, naming its line. Images are read as stored, an EXIF orientation ignored, as COLMAP
and hloc read them (:func:`capslight.image.read_image`).
"""

from __future__ import annotations

import fcntl
import os
import shutil
import sys
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import NoReturn

import h5py
import numpy as np
from tqdm import tqdm

from capslight.cli_args import REQUIRED, UsageError, option, parse_args, render_help, wants_help
from capslight.features.matcher_registry import match_features
from capslight.features.nearest_neighbours import PointMatches
from capslight.features.soft_matching import snap_to_keypoints
from capslight.image import list_images, read_image, resize_longer_side

__all__ = ["names_to_pair", "read_image_pairs", "unique_rows", "write_features", "write_matches", "export", "main"]


def names_to_pair(name0: str, name1: str, separator: str = "/") -> str:
    """hloc's pair key: ``name0`` and ``name1`` with ``/`` replaced by ``-``, joined by ``separator``."""
    return separator.join((name0.replace("/", "-"), name1.replace("/", "-")))


def read_image_pairs(path: str | Path) -> list[tuple[str, str]]:
    """An hloc pairs list: ``name0 name1`` per line (``#`` comments and blank lines ignored)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"pairs file not found: {path}")
    pairs = []
    for lineno, line in enumerate(path.read_text().splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        f = s.split()
        if len(f) != 2:
            raise ValueError(f"{path}:{lineno}: expected 2 fields (name0 name1), got {len(f)}")
        if f[0] == f[1]:
            # hloc's pair generators never list one; COLMAP rejects an image matched with itself
            raise ValueError(f"{path}:{lineno}: self pair ({f[0]} {f[1]}): an image matched with itself gives "
                             "identity matches, which COLMAP rejects; remove the line")
        pairs.append((f[0], f[1]))
    return pairs


def unique_rows(feats: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``feats`` without the rows that repeat an earlier row's location (to 0.01 px) and descriptor; every
    per-keypoint array (first dimension N) is subset alike, the first (strongest) row of each kept."""
    xy = np.asarray(feats["keypoints"], np.float32).reshape(-1, 2)
    n = len(xy)
    if n < 2:
        return feats
    desc = np.asarray(feats["descriptors"]).reshape(n, -1)
    loc = np.round(xy.astype(np.float64), 2)
    # one key per (location, descriptor): rows equal in both are duplicates, equal locations alone are not
    rows = np.concatenate([loc.view(np.uint8).reshape(n, -1), np.ascontiguousarray(desc).view(np.uint8).reshape(n, -1)],
                          axis=1)
    _, first = np.unique(rows, axis=0, return_index=True)
    if len(first) == n:
        return feats
    keep = np.sort(first)
    return {k: (v[keep] if isinstance(v, np.ndarray) and v.ndim >= 1 and len(v) == n and k != "image_hw" else v)
            for k, v in feats.items()}


def write_features(path: str | Path, name: str, feats: dict[str, np.ndarray], uncertainty: float = 1.0) -> None:
    """Add (or replace) one image's group in an hloc ``features.h5``."""
    with h5py.File(path, "a") as f:
        if name in f:
            del f[name]
        g = f.create_group(name)
        g.create_dataset("keypoints", data=np.asarray(feats["keypoints"], np.float32))
        g["keypoints"].attrs["uncertainty"] = float(uncertainty)
        for key in ("scales", "oris"):
            if key in feats:
                g.create_dataset(key, data=np.asarray(feats[key], np.float32))
        g.create_dataset("descriptors", data=np.ascontiguousarray(np.asarray(feats["descriptors"]).T))
        g.create_dataset("scores", data=np.asarray(feats["scores"], np.float32))
        h, w = (int(v) for v in feats["image_hw"])
        g.create_dataset("image_size", data=np.array([w, h], np.int64))


def write_matches(path: str | Path, name0: str, name1: str, indices: np.ndarray, scores: np.ndarray, n0: int,
                  separator: str = "/", sigma: np.ndarray | None = None) -> str:
    """Add one pair to an hloc ``matches.h5``; returns the pair key. ``sigma (M,)``: also ``sigma0 (N0,)``."""
    matches0 = np.full(n0, -1, np.int32)
    mscores0 = np.zeros(n0, np.float32)
    if len(indices):
        matches0[indices[:, 0]] = indices[:, 1]
        mscores0[indices[:, 0]] = scores
    key = names_to_pair(name0, name1, separator)
    with h5py.File(path, "a") as f:
        if key in f:
            del f[key]
        g = f.create_group(key)
        g.create_dataset("matches0", data=matches0)
        g.create_dataset("matching_scores0", data=mscores0)
        if sigma is not None:
            sigma0 = np.full(n0, np.nan, np.float32)
            if len(indices):
                sigma0[indices[:, 0]] = sigma
            g.create_dataset("sigma0", data=sigma0)
    return key


@contextmanager
def _partial(path: str | Path):
    """Write ``path`` under a temporary name beside it (a copy of the existing file, so groups are still added to
    it), renamed over ``path`` only when the block succeeds: a killed or failing export leaves ``path`` as it was
    (a killed one also leaves ``<name>.partial-<pid>``, never a file under the final name with some images)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.partial-{os.getpid()}")
    if path.is_file():
        shutil.copyfile(path, tmp)
    else:
        tmp.unlink(missing_ok=True)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _keys(path: Path, keys: list[str]) -> list[str]:
    """Those of ``keys`` that the HDF5 file ``path`` holds (none when there is no file)."""
    if not path.is_file():
        return []
    with h5py.File(path, "r") as f:
        return [k for k in keys if k in f]


def _check_output(path: Path, flag: str) -> None:
    """Refuse, before any image is read, an output path that cannot take an hloc file (a folder, a file of another
    kind, a path under a file)."""
    if path.is_dir():
        raise ValueError(f"{flag}{path} is a directory; give the file to write (e.g. {path / 'features.h5'})")
    if path.exists() and not path.is_file():
        raise ValueError(f"{flag}{path} exists and is not a regular file")
    if path.is_file() and not h5py.is_hdf5(path):
        # an existing hloc file is added to; any other file is someone else's, not ours to replace
        raise ValueError(f"{flag}{path} exists and is not an HDF5 file; give a new path or an hloc file to add to")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ValueError(f"{flag}{path}: {parent} is not a directory")
            break


@contextmanager
def _locked(path: Path):
    """Hold ``<path>.lock`` (``fcntl.flock``) while this export reads, extends and replaces ``path``: a second
    export into the same file waits, then adds its images to the first's file instead of replacing it with a copy
    taken before the first finished. The lock file is removed on release; the inode check makes that safe (a
    waiter that locked a removed file tries again)."""
    lock = path.with_name(f"{path.name}.lock")
    lock.parent.mkdir(parents=True, exist_ok=True)
    told = False
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            if not told:
                holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
                print(f"capslight-extract: waiting for {path}: another export (pid {holder}) is writing it",
                      file=sys.stderr, flush=True)
                told = True
            fcntl.flock(fd, fcntl.LOCK_EX)
        try:
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        lock.unlink(missing_ok=True)
        os.close(fd)


def _difference(g: h5py.Group, feats: dict[str, np.ndarray]) -> str | None:
    """How the stored hloc group ``g`` differs from ``feats`` in what matches index (keypoints, descriptors,
    image size); ``None`` when they agree (to float noise)."""
    kp, desc = np.asarray(feats["keypoints"], np.float32), np.asarray(feats["descriptors"])
    h, w = (int(v) for v in feats["image_hw"])
    if not all(k in g for k in ("keypoints", "descriptors", "image_size")):
        return f"the file's group has {sorted(g)}, not keypoints, descriptors and image_size"
    sw, sh = (int(v) for v in g["image_size"][()])
    if (sw, sh) != (w, h):
        return f"image size {sw}x{sh} in the file, {w}x{h} now"
    d_old, d_new = g["descriptors"].shape[0], desc.shape[1] if desc.ndim == 2 else -1
    if d_old != d_new:
        return f"{d_old}-d descriptors in the file, {d_new}-d now"
    old_kp = g["keypoints"][()]
    if len(old_kp) != len(kp):
        return f"{len(old_kp)} keypoints in the file, {len(kp)} now"
    if len(kp) and not np.allclose(old_kp, kp, atol=1e-3):
        return f"keypoints at other places (up to {np.abs(old_kp - kp).max():.3g} px apart)"
    old_desc = g["descriptors"][()].T.astype(np.float32)
    if len(kp) and not np.allclose(old_desc, desc.astype(np.float32), rtol=1e-3, atol=1e-4):
        return f"other descriptors (up to {np.abs(old_desc - desc.astype(np.float32)).max():.3g} apart)"
    return None


def _features(method, image: np.ndarray, path: Path, empty: dict) -> tuple[dict[str, np.ndarray], str | None]:
    """``method``'s features of ``image`` and ``None``; for an image too small for the method's network, its
    features with no keypoints and the reason (as COLMAP keeps an image without features: it stays in hloc's
    ``features.h5``, which hloc's import reads for every image of the folder, and is not registered)."""
    side = getattr(method, "min_side", 1)
    h, w = image.shape[:2]
    rh, rw = resize_longer_side(image, getattr(getattr(method, "cfg", None), "resize", None))[0].shape[:2]
    if min(rh, rw) < side:
        if "feats" not in empty:  # the method's arrays for an image without keypoints (their dims and dtypes)
            blank = np.full((max(64, side), max(64, side), 3), 128, np.uint8)
            f = method.extract(blank)
            n = len(f["keypoints"])
            empty["feats"] = {k: v[:0] for k, v in f.items()
                              if isinstance(v, np.ndarray) and v.ndim >= 1 and len(v) == n and k != "image_hw"}
        size = f"{w}x{h} px" + (f", {rw}x{rh} after resize" if (rh, rw) != (h, w) else "")
        return ({**empty["feats"], "image_hw": np.array([h, w])},
                f"{size}: shorter than the {side} px that {method.name} needs")
    try:
        return method.extract(image), None
    except ValueError as e:
        raise ValueError(f"image {path} ({w}x{h} px): {e}") from e


def export(image_dir: str | Path, features_path: str | Path, method, *, names: list[str] | None = None,
           pairs_path: str | Path | None = None, matches_path: str | Path | None = None, match_kwargs=None,
           separator: str = "/", progress: bool = True, snap_px: float = 2.0) -> dict:
    """Extract ``method``'s features for the images and (with ``pairs_path``) match the listed pairs.
    ``snap_px``: how far a ``caps_soft`` prediction may lie from the keypoint of image 1 it is written as.

    The outputs are checked before any image is read. An existing ``features.h5`` is added to: an image it holds
    already must come out the same (it is then kept as it is), else the export is refused naming the image and
    what differs, since the matches made from the file index its keypoints. Each output is written under a lock
    (:func:`_locked`) and appears under its name only when complete (:func:`_partial`)."""
    image_dir = Path(image_dir)
    features_path = Path(features_path)
    pairs = read_image_pairs(pairs_path) if pairs_path is not None else []
    if names is None:
        names = list_images(image_dir) if not pairs else sorted({n for p in pairs for n in p})
    for n in names:
        if not (image_dir / n).is_file():
            raise ValueError(f"image {n!r} not found in {image_dir}")
    if pairs and matches_path is None:
        raise ValueError("a pairs list needs matches_path (matches=)")
    outputs = [(features_path, "output=")] + ([(Path(matches_path), "matches=")] if pairs else [])
    for path, flag in outputs:
        _check_output(path, flag)
    if pairs and features_path.resolve() == Path(matches_path).resolve():
        raise ValueError(f"output= and matches= are the same file ({features_path}); give two files")
    feats, no_features, kept = {}, {}, []
    with ExitStack() as stack:
        for path in sorted({p.resolve() for p, _ in outputs}):  # one order: two exports never wait on each other
            stack.enter_context(_locked(path))
        with _partial(features_path) as tmp:
            held = _keys(tmp, names)
            # the images the file holds first: a conflict is found before any other image is extracted
            order = held + [n for n in names if n not in set(held)]
            empty: dict = {}
            for n in tqdm(order, desc=f"extract/{method.name}", disable=not progress):
                image = read_image(image_dir / n)
                f, why = _features(method, image, image_dir / n, empty)
                feats[n] = unique_rows(f)
                if why is not None:
                    no_features[n] = why
                    print(f"capslight-extract: {image_dir / n} ({why}): written with no keypoints", file=sys.stderr)
                if n in held:
                    with h5py.File(tmp, "r") as stored:
                        diff = _difference(stored[n], feats[n])
                    if diff is not None:
                        others = [m for m in held if m != n]
                        also = (f"; it holds {len(others)} other image(s) of this export too "
                                f"({', '.join(others[:5])}{', ...' if len(others) > 5 else ''})" if others else "")
                        raise ValueError(
                            f"{features_path} already holds {n!r} with other features than this export's ({diff})"
                            f"{also}. Replacing them would leave the matches computed from the stored keypoints "
                            f"pointing at other ones: write to a new output= (and matches=), or remove "
                            f"{features_path} and the matches made from it first. Nothing was written")
                    kept.append(n)  # the same features: the stored group stays as it is
                    continue
                write_features(tmp, n, feats[n], _uncertainty(method, image))
        out = {"features": str(features_path), "num_images": len(names)}
        if kept:
            out["kept_images"] = len(kept)
        if no_features:
            out["no_features"] = no_features
        if pairs:
            soft = (match_kwargs or {}).get("name") == "caps_soft"  # an image without keypoints has no maps to match
            with _partial(matches_path) as tmp:
                replaced = 0
                for a, b in tqdm(pairs, desc="match", disable=not progress):
                    for n in (a, b):
                        if n not in feats:
                            raise ValueError(f"{pairs_path}: pair ({a}, {b}) names {n!r}, which was not extracted")
                    if soft and min(len(feats[a]["keypoints"]), len(feats[b]["keypoints"])) == 0:
                        m = PointMatches(np.zeros(0, np.int64), np.zeros((0, 2), np.float32),
                                         np.zeros(0, np.float32), np.zeros(0, np.float32))
                    else:
                        m = match_features(feats[a], feats[b], match_kwargs, method, images=(
                            lambda a=a: read_image(image_dir / a), lambda b=b: read_image(image_dir / b)))
                    replaced += bool(_keys(tmp, [names_to_pair(a, b, separator)]))
                    if isinstance(m, PointMatches):  # predicted points onto image 1's keypoints: features.h5 stays
                        idx, rows = snap_to_keypoints(m, feats[b]["keypoints"], snap_px)
                        write_matches(tmp, a, b, idx, m.scores()[rows], len(feats[a]["keypoints"]), separator,
                                      sigma=m.sigma[rows])
                    else:
                        write_matches(tmp, a, b, m.indices, m.scores(), len(feats[a]["keypoints"]), separator)
            out.update(matches=str(matches_path), num_pairs=len(pairs))
            if replaced:
                out["replaced_pairs"] = replaced
    return out


def _uncertainty(method, image: np.ndarray) -> float:
    # hloc's keypoint uncertainty: 1 px of detection noise in the extracted image, in the stored image's pixels
    resize = getattr(getattr(method, "cfg", None), "resize", None)
    sx, sy = resize_longer_side(image, resize)[1]
    return float((1.0 / sx + 1.0 / sy) / 2.0)


@dataclass
class ExtractArgs:
    """hloc-compatible features.h5 (and, with pairs=, matches.h5) of an image folder: see capslight.features.export.

    method=caps takes the shipped weights, or ckpt=PATH; the frame search and caps_soft are CAPS's alone."""

    images: str = option(REQUIRED, help="image folder (group names are paths relative to it)")
    output: str = option(REQUIRED, help="features.h5 to write (or add to)")
    # RootSIFT by default: in hloc's reconstruction of the 10 sfm/sacre_coeur photos it registered all 10 more
    # often than SIFT; CAPS is method=caps (the shipped weights, or ckpt=PATH)
    method: str = option("rootsift", help="feature method (capslight.features.methods.method_names())")
    ckpt: str | None = option(None, help="method caps: a capslight checkpoint or weights file (null: shipped)")
    detector: str | None = option(None, help="keypoint detector (sift, orb, harris, ...; null: the method's own)")
    max_keypoints: int = option(2048, help="keypoints per image")
    superpoint_weights: str | None = option(None, help="local SuperPoint weights file (detector=superpoint)")
    device: str = option("cpu", help="method caps: torch device")
    coarse_weight: float | None = option(None, help="method caps: the coarse level's weight in coarse || fine "
                                                    "(null: the checkpoint's)")
    scales: list[float] | None = option(None, help="method caps: the descriptor pyramid's input scales, e.g. "
                                                   "[1,1.5,2] (null: the checkpoint's)")
    frame_rotations: list[float] | None = option(None, help="method caps, with pairs: the test-time frame search's "
                                                            "rotations (deg), e.g. [0,45,-45,90,-90]; not the paper's")
    frame_scales: list[float] | None = option(None, help="method caps, with pairs: the frame search's scales, e.g. "
                                                         "[1,1.41,2,0.71,0.5]")
    steer_rotation_bins: int | None = option(None, help="method caps: keypoint-frame steering, each keypoint "
                                                        "described turned by its SIFT orientation in this many bins "
                                                        "(e.g. 8; not the paper's; one descriptor per keypoint)")
    steer_scales: list[float] | None = option(None, help="method caps: steering's scales, blended around "
                                                         "steer_canonical_size / keypoint size "
                                                         "(e.g. [1,0.71,0.5,0.35,0.25])")
    steer_canonical_size: float = option(8.0, help="method caps: steering's canonical keypoint diameter (px)")
    steer_keep_upright: bool = option(False, help="method caps, steering with turns: the upright descriptor beside "
                                                  "the steered one (twice the width)")
    resize: int | None = option(None, help="longer image side before extraction (null: native)")
    pairs: str | None = option(None, help="hloc pairs list (name0 name1 per line): match these pairs")
    matches: str | None = option(None, help="matches.h5 to write (needs pairs)")
    ratio: float | None = option(None, help="matcher mnn: ratio test (null: mutual NN only)")
    matcher: str = option("mnn", help="mnn (mutual NN, with ratio) | lightglue (method disk|aliked) | caps_soft "
                                      "(method caps: soft matches, sigma0 in matches.h5)")
    sigma_max: float | None = option(None, help="caps_soft: keep sigma <= this (px)")
    top_k: int | None = option(None, help="caps_soft: then the k lowest sigmas")
    cycle_px: float = option(4.0, help="caps_soft: forward-backward check (px; 0: off)")
    temperature_factor: float = option(0.1, help="caps_soft: test-time softmax temperature, times the network's")
    snap_px: float = option(2.0, help="caps_soft: a prediction is written as image 1's nearest keypoint within this")
    pair_separator: str = option("/", help="hloc pair naming: / (current hloc) or _ (names_to_pair_old)")


def _usage_error(msg: str) -> NoReturn:
    print(f"capslight-extract: error: {msg} (capslight-extract --help lists the keys)", file=sys.stderr)
    raise SystemExit(2)


def main(argv: list[str] | None = None) -> int:
    """``capslight-extract images=DIR output=FILE [key=value ...]``; ``--help`` lists the keys. Exits 2 (SystemExit)
    on a bad command line; a failing export raises its ``ValueError``."""
    from capslight.features.methods import build_method, method_names

    argv = sys.argv[1:] if argv is None else argv
    if wants_help(argv):
        print(render_help(ExtractArgs, "capslight-extract", usage="capslight-extract images=DIR output=FILE "
                                                                  "[key=value ...]"))
        return 0
    try:
        a = parse_args(ExtractArgs, argv)
    except UsageError as e:
        _usage_error(str(e))
    if a.method not in method_names():
        _usage_error(f"method={a.method!r} is not one of {', '.join(method_names())}")
    if a.matcher not in ("mnn", "lightglue", "caps_soft"):
        _usage_error(f"matcher={a.matcher!r} is not one of mnn, lightglue, caps_soft")
    if a.pair_separator not in ("/", "_"):
        _usage_error(f"pair_separator={a.pair_separator!r} is not / or _")
    if a.pairs and not a.matches:
        _usage_error(f"pairs={a.pairs} needs matches=FILE: the matches.h5 to write")
    if a.matches and not a.pairs:
        _usage_error(f"matches={a.matches} needs pairs=FILE: the pairs list says which pairs to match (without it "
                     "only features.h5 is written)")
    if a.coarse_weight is not None and a.method != "caps":
        _usage_error(f"coarse_weight applies to method=caps, not {a.method}")
    if a.scales is not None and a.method != "caps":
        _usage_error(f"scales applies to method=caps, not {a.method}")
    frames = a.frame_rotations is not None or a.frame_scales is not None
    if frames and a.method != "caps":
        _usage_error(f"frame_rotations / frame_scales apply to method=caps, not {a.method}")
    if frames and not a.pairs:
        _usage_error("frame_rotations / frame_scales need pairs and matches: the frame search happens when a "
                     "pair is matched (features.h5 keeps the descriptors of the images as they are)")
    if frames and a.matcher != "mnn":
        _usage_error(f"frame_rotations / frame_scales need matcher=mnn, not {a.matcher}")
    steer = a.steer_rotation_bins is not None or a.steer_scales is not None
    if steer and a.method != "caps":
        _usage_error(f"steer_rotation_bins / steer_scales apply to method=caps, not {a.method}")
    if steer and frames:
        _usage_error("steer_* and frame_* (the frame search) do not combine; give one")
    if steer and a.matcher == "caps_soft":
        _usage_error("steer_* describe keypoints; matcher=caps_soft matches the dense maps and would not use them")
    caps_only = ("ckpt", "device", "coarse_weight", "frame_rotations_deg", "frame_scales", "scales",
                 "steer_rotation_bins", "steer_scales", "steer_canonical_size", "steer_keep_upright")
    opts = {"max_keypoints": a.max_keypoints, "detector": a.detector, "ckpt": a.ckpt, "device": a.device,
            "superpoint_weights": a.superpoint_weights, "resize": a.resize, "coarse_weight": a.coarse_weight,
            "frame_rotations_deg": a.frame_rotations, "frame_scales": a.frame_scales, "scales": a.scales,
            "steer_rotation_bins": a.steer_rotation_bins, "steer_scales": a.steer_scales,
            "steer_canonical_size": a.steer_canonical_size if steer else None,
            "steer_keep_upright": a.steer_keep_upright or None}
    if a.method != "caps":  # only CAPS has a checkpoint, a device, level weights, a pyramid, frames and steering
        opts = {k: v for k, v in opts.items() if k not in caps_only}
    opts = {k: v for k, v in opts.items() if v is not None or k == "resize"}
    method = build_method(a.method, **opts)
    if a.matcher == "caps_soft" and a.method != "caps":
        _usage_error(f"matcher=caps_soft needs method=caps, not {a.method}")
    match_kwargs = {"ratio": a.ratio} if a.matcher == "mnn" else {"name": a.matcher}
    if a.matcher == "caps_soft":
        match_kwargs.update(sigma_max=a.sigma_max, top_k=a.top_k, cycle_px=a.cycle_px or None,
                            temperature_factor=a.temperature_factor)
    out = export(a.images, a.output, method, pairs_path=a.pairs or None, matches_path=a.matches,
                 match_kwargs=match_kwargs, separator=a.pair_separator, snap_px=a.snap_px)
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
