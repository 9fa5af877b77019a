"""``capslight-data photos``: a folder of your own photos -> SfM poses (pycolmap) -> pose shards to fine-tune on.

Camera-pose supervision needs posed images only (no depth, no correspondences), and SfM gives poses for any photo
collection. The loop:

1. **Check the folder** (:func:`list_images`): a missing or empty folder, a single image or files that do not decode
   are errors naming the folder or the files.
2. **SfM** (:func:`run_sfm`, all pycolmap): SIFT extraction into a COLMAP database, matching (exhaustive up to
   ``exhaustive_max`` images, sequential with quadratic overlap beyond: it needs no vocabulary tree, which would be a
   download), incremental mapping with a fixed random seed, then undistortion of the largest model to PINHOLE
   cameras (the shards have no distortion parameters). One camera for all photos by default (one phone or camera,
   no zoom): without EXIF focal lengths, per-image intrinsics (``single_camera=False``) are poorly constrained
   (measured on the test scene: focal lengths off by 30% to 5000x, rotations off by 23 degrees median).
3. **Pairs by covisibility** (:func:`select_pairs`): image pairs sharing at least ``min_shared`` 3D points with a
   relative rotation in ``[min_rotation_deg, max_rotation_deg]``, the ``pairs_per_image`` best partners of each
   image; a seeded ``val_fraction`` of them is held out as the validation split.
4. **Shards** through the pair-shard writer the converters use (:func:`capslight.data.shard_build.write_pair_shards`):
   ``out/train/<scene>_<k>.h5``, ``out/val/<scene>_<k>.h5``, so ``data.root=out`` trains on them.
5. **Sparse points** (:func:`write_points`, :func:`sfm_matches`): the model's 2D observations of its 3D points, in
   the pixels of the stored (undistorted, resized) images, as ``out/sfm/points.h5``: depth-free ground-truth
   correspondences for validation.

Images that do not register are listed by name in the printed summary and in ``out/summary.json``.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import h5py
import numpy as np

from capslight.data.converters import covisible_pairs, load_image_record
from capslight.data.shard_build import ImageRecord, write_pair_shards
from capslight.data.shards import ShardReader, validate_pair

__all__ = [
    "IMAGE_EXTENSIONS",
    "PhotosError",
    "list_images",
    "run_sfm",
    "select_pairs",
    "write_points",
    "read_points",
    "sfm_matches",
    "photos_to_shards",
    "check_shard_against_points",
    "format_summary",
    "photos_main",
]

log = logging.getLogger(__name__)

IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".ppm", ".pgm", ".bmp", ".tif", ".tiff", ".webp")
_STR = h5py.string_dtype("utf-8")


class PhotosError(ValueError):
    """A folder of photos cannot be used (missing, empty, one image, unreadable files, nothing registers)."""


# -- 1. the folder ---------------------------------------------------------------------------------------------------
def list_images(folder: str | Path) -> list[str]:
    """Image files under ``folder`` (recursive, hidden entries skipped), as sorted paths relative to it.

    Every file with an image extension is decoded once (OpenCV), so an unreadable one is named here rather than
    silently skipped by the feature extractor. Raises :class:`PhotosError` naming the folder or the files.
    """
    folder = Path(folder)
    if not folder.exists():
        raise PhotosError(f"images={folder}: no such folder")
    if not folder.is_dir():
        raise PhotosError(f"images={folder}: not a folder")
    files = [p for p in sorted(folder.rglob("*")) if p.is_file()
             and not any(part.startswith(".") for part in p.relative_to(folder).parts)]
    names = [p.relative_to(folder).as_posix() for p in files if p.suffix.lower() in IMAGE_EXTENSIONS]
    if not names:
        other = f" (it holds {len(files)} other file(s), e.g. {files[0].name})" if files else " (it is empty)"
        raise PhotosError(f"images={folder}: no image files ({', '.join(IMAGE_EXTENSIONS)}){other}")
    if len(names) < 2:
        raise PhotosError(f"images={folder}: only one image ({names[0]}); SfM needs at least 2 overlapping photos "
                          "(better 5 or more)")
    bad = [n for n in names if cv2.imread(str(folder / n), cv2.IMREAD_UNCHANGED) is None]
    if bad:
        raise PhotosError(f"images={folder}: {len(bad)} of {len(names)} image file(s) cannot be decoded: "
                          f"{', '.join(bad)} (remove or re-save them)")
    return names


# -- 2. SfM ------------------------------------------------------------------------------------------------------------
class _Bar:
    """A tqdm bar driven by pycolmap's per-image callbacks (they run on the mapper's thread)."""

    def __init__(self, total: int, desc: str, enabled: bool):
        from tqdm.auto import tqdm

        self.bar = tqdm(total=total, desc=desc, unit="image", disable=not enabled)

    def step(self, n: int = 1) -> None:
        self.bar.update(n)

    def close(self) -> None:
        self.bar.close()


def run_sfm(
    images: str | Path,
    work: str | Path,
    names: list[str],
    exhaustive_max: int = 50,
    sequential_overlap: int = 10,
    seed: int = 0,
    camera_model: str = "SIMPLE_RADIAL",
    single_camera: bool = True,
    sift_max_size: int = 1600,
    num_threads: int = -1,
    progress: bool = True,
    verbose: bool = False,
) -> dict[str, Any]:
    """SIFT + matching + incremental mapping of ``names`` under ``images``; the largest model, undistorted.

    Writes ``work/database.db``, ``work/sparse/<k>/`` (every model) and ``work/undistorted/{images,sparse}`` (the
    largest model with PINHOLE cameras and its undistorted images). Returns ``{"model": path, "images": path,
    "matching": "exhaustive"|"sequential", "models": [registered images per model], "registered": [names],
    "unregistered": [names]}``. Raises :class:`PhotosError` when no model is reconstructed. COLMAP's own log
    (glog, stderr) is limited to warnings unless ``verbose``.
    """
    import pycolmap

    level = pycolmap.logging.minloglevel
    if not verbose:
        pycolmap.logging.minloglevel = 1  # WARNING: the progress bars say where it is
    try:
        return _run_sfm(pycolmap, Path(images), Path(work), names, exhaustive_max, sequential_overlap, seed,
                        camera_model, single_camera, sift_max_size, num_threads, progress)
    finally:
        pycolmap.logging.minloglevel = level


def _run_sfm(pycolmap, images, work, names, exhaustive_max, sequential_overlap, seed, camera_model, single_camera,
             sift_max_size, num_threads, progress) -> dict[str, Any]:

    db = work / "database.db"
    sparse = work / "sparse"
    undist = work / "undistorted"
    stale = [p.name for p in (db, sparse, undist) if p.exists()]
    if stale:  # a stale database would mix runs, and deleting it is not this function's call
        raise PhotosError(f"work={work} already holds {', '.join(stale)} of an earlier SfM run; SfM starts from "
                          "scratch in a new or emptied folder")
    work.mkdir(parents=True, exist_ok=True)
    sparse.mkdir()
    pycolmap.set_random_seed(seed)
    dev = pycolmap.Device.cpu

    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = camera_model
    ext = pycolmap.FeatureExtractionOptions()
    ext.max_image_size = sift_max_size
    ext.num_threads = num_threads
    mode = pycolmap.CameraMode.SINGLE if single_camera else pycolmap.CameraMode.AUTO
    stages = ["features", "matching", "mapping", "undistortion"]
    from tqdm.auto import tqdm

    bar = tqdm(stages, desc="sfm", unit="stage", disable=not progress)
    bar.set_postfix_str("SIFT")
    pycolmap.extract_features(db, images, image_names=names, camera_mode=mode, reader_options=reader,
                              extraction_options=ext, device=dev)
    bar.update(1)
    mopts = pycolmap.FeatureMatchingOptions()
    mopts.num_threads = num_threads
    if len(names) <= exhaustive_max:
        matching = "exhaustive"
        bar.set_postfix_str(f"exhaustive, {len(names)} images")
        pycolmap.match_exhaustive(db, matching_options=mopts, device=dev)
    else:
        matching = "sequential"
        bar.set_postfix_str(f"sequential, overlap {sequential_overlap}")
        popts = pycolmap.SequentialPairingOptions()
        popts.overlap = sequential_overlap
        popts.quadratic_overlap = True
        popts.loop_detection = False  # needs a vocabulary tree file
        pycolmap.match_sequential(db, matching_options=mopts, pairing_options=popts, device=dev)
    bar.update(1)
    bar.set_postfix_str("incremental mapping")
    opts = pycolmap.IncrementalPipelineOptions()
    opts.random_seed = seed
    opts.num_threads = num_threads
    reg_bar = _Bar(len(names), "registered", progress)
    try:
        recs = pycolmap.incremental_mapping(db, images, sparse, opts,
                                            initial_image_pair_callback=lambda: reg_bar.step(2),
                                            next_image_callback=reg_bar.step)
    finally:
        reg_bar.close()
    bar.update(1)
    if not recs:
        bar.close()
        raise PhotosError(f"images={images}: SfM reconstructed no model from {len(names)} images (too little "
                          "overlap or texture between the photos?)")
    sizes = {k: r.num_reg_images() for k, r in recs.items()}
    best = max(sizes, key=lambda k: (sizes[k], -k))
    rec = recs[best]
    registered = sorted(im.name for im in rec.images.values() if im.has_pose)
    bar.set_postfix_str("undistortion")
    pycolmap.undistort_images(undist, sparse / str(best), images)
    bar.update(1)
    bar.close()
    return {"model": undist / "sparse", "images": undist / "images", "matching": matching,
            "models": sorted(sizes.values(), reverse=True), "registered": registered,
            "unregistered": sorted(set(names) - set(registered))}


# -- 3. pairs ----------------------------------------------------------------------------------------------------------
@dataclass
class PosedImage:
    """One registered image of the model: capslight intrinsics (pixel-centre origin), pose and its 3D points."""

    name: str
    K: np.ndarray
    T_w2c: np.ndarray
    xy: np.ndarray  # (M, 2) observations of 3D points, capslight pixels of the model's image
    point_ids: np.ndarray  # (M,) int64 ids of those 3D points


def posed_images(model: str | Path, pixel_offset: float = 0.5) -> dict[int, PosedImage]:
    """The registered images of a PINHOLE/SIMPLE_PINHOLE COLMAP model (``pycolmap.Reconstruction``) by image id."""
    import pycolmap

    rec = pycolmap.Reconstruction(str(model))
    out: dict[int, PosedImage] = {}
    for iid, im in rec.images.items():
        if not im.has_pose:
            continue
        cam = rec.cameras[im.camera_id]
        if cam.model_name not in ("PINHOLE", "SIMPLE_PINHOLE"):
            raise PhotosError(f"{model}: camera {im.camera_id} is {cam.model_name}; undistort the model first")
        K = np.asarray(cam.calibration_matrix(), np.float64).copy()
        K[:2, 2] -= pixel_offset  # COLMAP measures from the top-left corner, capslight from the pixel centre
        T = np.eye(4)
        T[:3, :] = np.asarray(im.cam_from_world().matrix(), np.float64)
        obs = [(p.xy, p.point3D_id) for p in im.points2D if p.has_point3D()]
        xy = np.array([o[0] for o in obs], np.float64).reshape(-1, 2) - pixel_offset
        ids = np.array([o[1] for o in obs], np.int64)
        out[int(iid)] = PosedImage(im.name, K, T, xy, ids)
    return out


def select_pairs(
    imgs: dict[int, PosedImage],
    min_shared: int = 30,
    pairs_per_image: int | None = 20,
    min_rotation_deg: float = 0.0,
    max_rotation_deg: float | None = 80.0,
    dropped: list[str] | None = None,
) -> list[dict[str, Any]]:
    """Covisible pairs: at least ``min_shared`` shared 3D points, relative rotation in the range.

    Each image keeps its ``pairs_per_image`` partners with most shared points (a pair is kept when either image
    keeps it). Returns dicts ``{"a", "b" (image ids), "shared", "overlap" (shared / min points of either image),
    "rotation_deg"}``, most shared first. A pair without baseline (e.g. a photo and its byte-identical copy, which
    SfM registers at one pose) is dropped before the cut, with a warning naming both images, and listed in
    ``dropped`` when a list is given: ``capslight-data check`` and the loader refuse such a pair.
    """
    ids = sorted(imgs)
    cand = covisible_pairs({i: set(imgs[i].point_ids.tolist()) for i in ids},
                           {i: imgs[i].T_w2c[:3, :3] for i in ids}, min_shared, min_rotation_deg, max_rotation_deg)
    bad = {(c["a"], c["b"]): validate_pair(0, 1, 2, imgs[c["a"]].T_w2c, imgs[c["b"]].T_w2c) for c in cand}
    named = [f"{imgs[a].name} - {imgs[b].name}: {why}" for (a, b), why in bad.items() if why]
    if named:
        log.warning("dropped %d pair(s) that check would refuse: %s", len(named), "; ".join(named))
        if dropped is not None:
            dropped.extend(named)
        cand = [c for c in cand if not bad[(c["a"], c["b"])]]
    if pairs_per_image is None:
        return cand
    keep: set[tuple[int, int]] = set()
    for i in ids:
        mine = [c for c in cand if i in (c["a"], c["b"])][:pairs_per_image]
        keep.update((c["a"], c["b"]) for c in mine)
    return [c for c in cand if (c["a"], c["b"]) in keep]


# -- 5. sparse points as ground truth ----------------------------------------------------------------------------------
def write_points(path: str | Path, observations: dict[str, tuple[np.ndarray, np.ndarray]], attrs: dict) -> Path:
    """``observations[name] = (xy (M, 2) stored-image pixels, point ids (M,))`` -> an HDF5 file (atomic write).

    Layout: ``/images/name`` str ``(N,)``, ``/obs/image`` int32 ``(O,)`` (index into the names), ``/obs/xy``
    float32 ``(O, 2)``, ``/obs/point3d`` int64 ``(O,)``; attrs ``format = "capslight-sfm-points"``, ``version = 1``.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    names = sorted(observations)
    with h5py.File(tmp, "w") as f:
        f.attrs["format"] = "capslight-sfm-points"
        f.attrs["version"] = 1
        for k, v in attrs.items():
            f.attrs[k] = v
        f.create_dataset("images/name", data=np.array(names, dtype=object), dtype=_STR)
        img = np.concatenate([np.full(len(observations[n][1]), j, np.int32) for j, n in enumerate(names)])
        f.create_dataset("obs/image", data=img)
        f.create_dataset("obs/xy", data=np.concatenate([observations[n][0] for n in names]).astype(np.float32))
        f.create_dataset("obs/point3d", data=np.concatenate([observations[n][1] for n in names]).astype(np.int64))
    tmp.replace(path)
    return path


def read_points(path: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The inverse of :func:`write_points`: ``{name: (xy (M, 2) float32, point ids (M,) int64)}``."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"SfM points file not found: {path}")
    with h5py.File(path, "r") as f:
        if f.attrs.get("format") != "capslight-sfm-points":
            raise ValueError(f"{path}: not a capslight SfM points file (format={f.attrs.get('format')!r})")
        names = [n.decode() if isinstance(n, bytes) else str(n) for n in f["images/name"][()]]
        img, xy, pid = f["obs/image"][()], f["obs/xy"][()], f["obs/point3d"][()]
    return {n: (xy[img == j], pid[img == j]) for j, n in enumerate(names)}


def sfm_matches(points: dict[str, tuple[np.ndarray, np.ndarray]], name0: str, name1: str) -> np.ndarray:
    """Ground-truth correspondences of two stored images from shared 3D points: ``(M, 4)`` = ``x0, y0, x1, y1``."""
    for n in (name0, name1):
        if n not in points:
            raise KeyError(f"image {n!r} has no SfM points (not registered, or not in this points file)")
    xy0, id0 = points[name0]
    xy1, id1 = points[name1]
    common, i0, i1 = np.intersect1d(id0, id1, assume_unique=False, return_indices=True)
    return np.concatenate([xy0[i0], xy1[i1]], axis=1).astype(np.float32).reshape(len(common), 4)


# -- the output folder -------------------------------------------------------------------------------------------------
# ``out`` is claimed by a marker file before anything is written into it. ``overwrite=true`` deletes only the files a
# marker vouches for: those it lists (a finished run), or, for a run that stopped early, the files of this command's
# layout under a folder that was empty when the run claimed it. Any other file makes the run refuse, deleting nothing.
MARKER = ".capslight-photos.json"
_LAYOUT = ("train", "val", "sfm", "summary.json")  # what photos_to_shards writes under out/


def _refuse_overlap(images: Path, out: Path) -> None:
    """``out`` and ``images`` must not contain each other: a rerun would list or overwrite the other's files."""
    img, dst = images.resolve(), out.resolve()
    if img == dst:
        raise PhotosError(f"out={out} is the images folder; write the shards to a folder outside it")
    if dst.is_relative_to(img):
        raise PhotosError(f"out={out} is inside images={images}; write the shards to a folder outside it (the "
                          "images folder is read recursively)")
    if img.is_relative_to(dst):
        raise PhotosError(f"images={images} is inside out={out}; write the shards to a folder outside the photos")


def _files_under(folder: Path) -> list[str]:
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file() or p.is_symlink())


def _write_marker(out: Path, images: Path, complete: bool) -> None:
    files = [f for f in _files_under(out) if f != MARKER] if complete else []
    doc = {"command": "capslight-data photos", "images": str(images.resolve()), "complete": complete,
           "files": files}
    tmp = out / (MARKER + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1))
    tmp.replace(out / MARKER)


def _claim_out(out: Path, images: Path, overwrite: bool) -> None:
    """Make ``out`` this run's: new or empty, or (``overwrite``) an earlier photos output whose files are removed.

    Raises :class:`PhotosError`, deleting nothing, when ``out`` holds anything that an earlier photos run did not
    write (named), or is not empty and ``overwrite`` is off.
    """
    if out.exists() and not out.is_dir():
        raise PhotosError(f"out={out} exists and is not a folder")
    present = _files_under(out) if out.is_dir() else []
    empty_dirs = out.is_dir() and not present and any(out.iterdir())
    if present or empty_dirs:
        if not overwrite:
            raise PhotosError(f"out={out} is not empty; choose a new folder or pass overwrite=true (replaces only "
                              "what an earlier capslight-data photos run wrote there)")
        marker = out / MARKER
        try:
            doc = json.loads(marker.read_text())
            if doc.get("command") != "capslight-data photos":
                raise ValueError(doc.get("command"))
        except (OSError, ValueError, AttributeError):
            raise PhotosError(f"out={out}: overwrite=true replaces only a capslight-data photos output, and this "
                              f"folder has no readable {MARKER}; nothing was deleted (choose a new folder)") from None
        if doc.get("complete"):
            vouched = set(doc.get("files") or [])
        else:  # a run that stopped early claimed an empty folder: its files are those of the layout
            vouched = {f for f in present if f.split("/", 1)[0] in _LAYOUT}
        foreign = [f for f in present if f not in vouched and f not in (MARKER, MARKER + ".tmp")]
        if foreign:
            shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5 else "")
            raise PhotosError(f"out={out} holds {len(foreign)} file(s) that capslight-data photos did not write "
                              f"({shown}); nothing was deleted: move them away or choose a new folder")
        for f in present:
            if f != MARKER:
                (out / f).unlink()
        for d in sorted((p for p in out.rglob("*") if p.is_dir()), key=lambda p: len(p.parts), reverse=True):
            if not any(d.iterdir()):
                d.rmdir()
    out.mkdir(parents=True, exist_ok=True)
    _write_marker(out, images, complete=False)


# -- the whole loop ----------------------------------------------------------------------------------------------------
def _stats(v: list[float]) -> dict[str, float]:
    if not v:
        return {"min": 0.0, "median": 0.0, "max": 0.0}
    return {"min": round(float(np.min(v)), 2), "median": round(float(np.median(v)), 2),
            "max": round(float(np.max(v)), 2)}


def photos_to_shards(
    images: str | Path,
    out: str | Path,
    scene: str | None = None,
    max_size: int | None = 640,
    min_shared: int = 30,
    pairs_per_image: int | None = 20,
    min_rotation_deg: float = 0.0,
    max_rotation_deg: float | None = 80.0,
    val_fraction: float = 0.1,
    seed: int = 0,
    exhaustive_max: int = 50,
    sequential_overlap: int = 10,
    camera_model: str = "SIMPLE_RADIAL",
    single_camera: bool = True,
    num_keypoints: int = 1024,
    pairs_per_shard: int = 1000,
    overwrite: bool = False,
    progress: bool = True,
    verbose: bool = False,
) -> dict[str, Any]:
    """The whole loop (module docstring). Returns the summary that is also written to ``out/summary.json``.

    ``out`` must be new or empty unless ``overwrite``; then it must be an earlier photos output (its marker file
    ``.capslight-photos.json`` lists what that run wrote), and only those files are deleted. ``out`` and ``images``
    must not contain each other.
    """
    t0 = time.time()
    images, out = Path(images), Path(out)
    if not 0 <= val_fraction < 1:
        raise PhotosError(f"val_fraction={val_fraction} must be in [0, 1)")
    if max_rotation_deg is not None and max_rotation_deg < min_rotation_deg:
        raise PhotosError(f"max_rotation_deg={max_rotation_deg} is below min_rotation_deg={min_rotation_deg}")
    _refuse_overlap(images, out)
    names = list_images(images)
    _claim_out(out, images, overwrite)
    scene = scene or (images.parent.name if images.name == "images" else images.name) or "photos"

    sfm = run_sfm(images, out / "sfm", names, exhaustive_max=exhaustive_max, sequential_overlap=sequential_overlap,
                  seed=seed, camera_model=camera_model, single_camera=single_camera, progress=progress,
                  verbose=verbose)
    imgs = posed_images(sfm["model"])
    degenerate: list[str] = []
    pairs = select_pairs(imgs, min_shared, pairs_per_image, min_rotation_deg, max_rotation_deg, dropped=degenerate)
    if not pairs:
        raise PhotosError(f"images={images}: {len(imgs)} image(s) registered but no pair shares >= {min_shared} 3D "
                          f"points with a rotation in [{min_rotation_deg}, {max_rotation_deg}] degrees")
    # Held-out pairs (not images: a single place has too few photos to spare some) for the validation split.
    rng = np.random.default_rng(seed)
    n_val = int(round(val_fraction * len(pairs)))
    n_val = min(max(n_val, 1 if val_fraction > 0 else 0), len(pairs) - 1)
    val_idx = set(rng.choice(len(pairs), n_val, replace=False).tolist()) if n_val else set()
    split_pairs = {"train": [p for i, p in enumerate(pairs) if i not in val_idx],
                   "val": [p for i, p in enumerate(pairs) if i in val_idx]}

    stored_K: dict[str, np.ndarray] = {}  # K of each stored image (after resizing), for the points below

    def load(key: str) -> ImageRecord:
        im = imgs[int(key)]
        rec = load_image_record(sfm["images"] / im.name, im.name, scene, im.K, im.T_w2c, max_size)
        stored_K[key] = rec.K
        return rec

    shards: dict[str, list[str]] = {}
    for split, sp in split_pairs.items():
        keyed = [(str(p["a"]), str(p["b"]), float(p["overlap"])) for p in sp]
        paths = write_pair_shards(out / split, scene, keyed, load, pairs_per_shard, num_keypoints,
                                  attrs={"source": "photos", "scene": scene, "split": split}, progress=progress)
        shards[split] = [str(p) for p in paths] if keyed else []

    # Observations mapped into the stored images' pixels: resizing is affine, A = K_stored K_model^-1.
    obs = {}
    for key, K in stored_K.items():
        im = imgs[int(key)]
        A = K @ np.linalg.inv(im.K)
        obs[im.name] = ((im.xy @ A[:2, :2].T + A[:2, 2]).astype(np.float32), im.point_ids)
    write_points(out / "sfm" / "points.h5", obs, {"scene": scene})

    import pycolmap

    model = pycolmap.Reconstruction(str(sfm["model"]))
    tracks = [p.track.length() for p in model.points3D.values()]
    rots = [p["rotation_deg"] for p in pairs]
    summary = {
        "images": len(names),
        "registered": len(sfm["registered"]),
        "unregistered": sfm["unregistered"],
        "models": sfm["models"],
        "matching": sfm["matching"],
        "points3d": len(tracks),
        "mean_track_length": round(float(np.mean(tracks)), 3) if tracks else 0.0,
        "mean_reprojection_error_px": round(float(model.compute_mean_reprojection_error()), 3),
        "pairs": {k: len(v) for k, v in split_pairs.items()},
        "dropped_degenerate": degenerate,
        "rotation_deg": _stats(rots),
        "shared_points": _stats([p["shared"] for p in pairs]),
        "images_in_pairs": len(stored_K),
        "scene": scene,
        "seed": seed,
        "shards": shards,
        "points": str(out / "sfm" / "points.h5"),
        "seconds": round(time.time() - t0, 1),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    _write_marker(out, images, complete=True)
    return summary


def check_shard_against_points(shard: str | Path, points_path: str | Path) -> dict[str, float]:
    """Median Sampson error (px) of the SfM correspondences of every pair of a shard under the shard's poses.

    A consistency check of the written shards (poses, intrinsics after resizing, pixel convention): small values
    (about a pixel) mean the stored geometry and the stored points agree.
    """
    import torch
    from kornia.geometry.epipolar import sampson_epipolar_distance

    from capslight.geometry import fundamental_from_pose, relative_pose

    pts = read_points(points_path)
    errs = []
    with ShardReader(shard) as r:
        for i in range(len(r)):
            p = r.pair(i)
            c0, c1 = r.camera(p["image0"]), r.camera(p["image1"])
            m = torch.from_numpy(sfm_matches(pts, c0["name"], c1["name"])).double()
            if not len(m):
                continue
            T = torch.from_numpy(relative_pose(c0["T_w2c"], c1["T_w2c"]))[None]
            F = fundamental_from_pose(torch.from_numpy(c0["K"])[None], torch.from_numpy(c1["K"])[None], T)
            d = sampson_epipolar_distance(m[None, :, :2], m[None, :, 2:], F, squared=False)
            errs.append(float(d.median()))
    return {"pairs": len(errs), "median_sampson_px": float(np.median(errs)) if errs else float("nan")}


def format_summary(s: dict[str, Any]) -> str:
    """The printed form of a :func:`photos_to_shards` summary."""
    rd, sh = s["rotation_deg"], s["shared_points"]
    lines = [
        f"scene {s['scene']}: {s['registered']} of {s['images']} images registered ({s['matching']} matching; "
        f"models of {', '.join(map(str, s['models']))} images, the largest kept)",
        f"  {s['points3d']} 3D points, mean track length {s['mean_track_length']:.2f}, mean reprojection error "
        f"{s['mean_reprojection_error_px']:.2f} px",
        f"  pairs: {s['pairs']['train']} train + {s['pairs']['val']} val over {s['images_in_pairs']} images; "
        f"rotation {rd['min']:.1f}/{rd['median']:.1f}/{rd['max']:.1f} deg, shared points "
        f"{sh['min']:.0f}/{sh['median']:.0f}/{sh['max']:.0f} (min/median/max)",
    ]
    if s["unregistered"]:
        lines.append(f"  NOT registered ({len(s['unregistered'])}): {', '.join(s['unregistered'])}")
    if s.get("dropped_degenerate"):
        lines.append(f"  DROPPED pairs without baseline ({len(s['dropped_degenerate'])}, duplicate photos?): "
                     f"{'; '.join(s['dropped_degenerate'])}")
    lines.append(f"  shards: {', '.join(s['shards']['train'] + s['shards']['val'])}")
    lines.append(f"  SfM points (depth-free ground truth): {s['points']}; summary: "
                 f"{Path(s['points']).parent.parent / 'summary.json'}  ({s['seconds']} s)")
    return "\n".join(lines)


def photos_main(a: dict[str, Any]) -> int:
    """``capslight-data photos`` (keys as parsed by :mod:`capslight.data.cli`)."""
    s = photos_to_shards(a["images"], a["out"], scene=a["scene"], max_size=a["max_size"], min_shared=a["min_shared"],
                         pairs_per_image=a["pairs_per_image"], min_rotation_deg=a["min_rotation_deg"],
                         max_rotation_deg=a["max_rotation_deg"], val_fraction=a["val_fraction"], seed=a["seed"],
                         exhaustive_max=a["exhaustive_max"], sequential_overlap=a["sequential_overlap"],
                         camera_model=a["camera_model"], single_camera=a["single_camera"],
                         num_keypoints=a["keypoints"], overwrite=a["overwrite"], verbose=a["verbose"])
    print(format_summary(s))
    return 0
