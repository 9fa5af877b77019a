"""A real training corpus: scene folders of photos -> per-scene SfM (``capslight-data photos``) -> shards split by scene.

Two commands (``capslight.data.cli``):

* ``capslight-data corpus root=DIR out=DIR``: every scene folder ``root/<scene>/images/`` (or ``root/<scene>/``
  holding the images) goes through :func:`capslight.data.photos.photos_to_shards` into ``out/scenes/<scene>/``;
  then each scene's shards are placed (hard links, copies where the file system has none) in ``out/val/`` for the
  validation scenes and in ``out/train/`` for the others, so ``data.root=out`` trains on the training scenes and
  validates on scenes it never saw (the split is by scene, not by pair: pairs of one place share its look, and a
  pair-level split would validate on the training places). A scene that fails (too few photos, no model, no pair,
  shards that fail ``capslight-data check``) is named with its error and the rest go on. ``out/summary.json`` and
  ``out/summary.md`` hold the table (photos, registered, 3D points, pairs per scene). A rerun skips each scene whose
  fingerprint (the bytes of its images and the SfM/pair/shard options) matches its earlier successful build, so
  only new or changed scenes pay for SfM; changing the validation scenes only re-places links.
* ``capslight-data corpus-root manifest=FILE sources=DIR root=DIR``: rebuilds such a root from a manifest
  (``conf/corpus/real_v1.yaml``) and checkouts of its source repositories, verifying the sha256 of every source file
  and of every prepared image, naming each mismatch (``corpus-root manifest=FILE root=DIR verify_only=true``
  checks a root that is already there).

Preparation of an image (:func:`prepare_image`): EXIF orientation applied, the longer side shrunk to at most
``max_side`` pixels (Lanczos), JPEG at ``quality`` with the rest of the EXIF kept (camera make and model, focal
length: COLMAP's focal prior) and the orientation tag set to 1; ICC profile and EXIF thumbnail dropped. With the
Pillow version named in the manifest the output is byte-identical (it reproduces ``shared/data/train_photos``).

Layout of ``out``::

    out/.capslight-corpus.json   what this command wrote (scene fingerprints, placed shards): reruns trust only it
    out/scenes/<scene>/          one photos output per scene (its own marker, train/, sfm/, summary.json)
    out/train/<scene>_<k>.h5     the training scenes' shards
    out/val/<scene>_<k>.h5       the validation scenes' shards
    out/summary.json, summary.md the table

``capslight-data check path='out/*/*.h5'`` checks exactly the placed shards (``out/scenes`` also holds the SfM
points files, which are not shards).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "CorpusError",
    "MANIFEST_FORMAT",
    "PHOTOS_KEYS",
    "sha256_bytes",
    "sha256_file",
    "prepare_image",
    "find_scenes",
    "scene_fingerprint",
    "choose_val_scenes",
    "build_corpus",
    "format_table",
    "load_manifest",
    "verify_root",
    "build_root",
    "corpus_main",
    "corpus_root_main",
]

MARKER = ".capslight-corpus.json"
MANIFEST_FORMAT = "capslight-corpus-manifest"
SPLITS = ("train", "val")
# The photos options that change what a scene's build writes: all of them enter the scene's fingerprint.
PHOTOS_KEYS = ("max_size", "min_shared", "pairs_per_image", "min_rotation_deg", "max_rotation_deg", "seed",
               "exhaustive_max", "sequential_overlap", "camera_model", "single_camera", "num_keypoints")


class CorpusError(ValueError):
    """A corpus root, output folder or manifest cannot be used (the message names the culprit)."""


# -- hashing and preparing images --------------------------------------------------------------------------------------
def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def prepare_image(data: bytes, max_side: int = 1024, quality: int = 92) -> bytes:
    """Source image bytes -> the corpus's JPEG bytes (module docstring): upright, longer side <= ``max_side``.

    The EXIF is kept because COLMAP reads its focal length as the prior; the orientation tag is set to 1 because
    the pixels are already turned (a reader applying it again would turn them twice).
    """
    from PIL import Image, ImageOps

    im = Image.open(io.BytesIO(data))
    im = ImageOps.exif_transpose(im).convert("RGB")
    exif = im.getexif()
    exif[0x0112] = 1  # Orientation: the pixels are upright now
    w, h = im.size
    scale = max_side / max(w, h)
    if scale < 1:
        im = im.resize((round(w * scale), round(h * scale)), Image.LANCZOS)
    buf = io.BytesIO()
    im.save(buf, "JPEG", quality=quality, exif=exif.tobytes())
    return buf.getvalue()


# -- the scenes of a root ----------------------------------------------------------------------------------------------
def find_scenes(root: str | Path) -> dict[str, Path]:
    """``{scene: images folder}`` for each non-hidden subfolder of ``root`` (``<scene>/images/`` if there is one,
    else ``<scene>/`` itself), sorted by name. Raises :class:`CorpusError` for a missing root or one without
    subfolders."""
    root = Path(root)
    if not root.is_dir():
        raise CorpusError(f"root={root}: no such folder")
    scenes = {p.name: (p / "images" if (p / "images").is_dir() else p)
              for p in sorted(root.iterdir()) if p.is_dir() and not p.name.startswith(".")}
    if not scenes:
        raise CorpusError(f"root={root}: no scene folders (expected <root>/<scene>/images/ or <root>/<scene>/ of "
                          "images)")
    return scenes


def scene_fingerprint(images: Path, names: list[str], options: dict[str, Any]) -> str:
    """sha256 over the image names and bytes, the photos options and the converters' version: equal fingerprints
    build equal shards, so a rerun may keep the earlier build."""
    from capslight import __version__
    from capslight.data.shard_build import CONVERTER_VERSION

    h = hashlib.sha256(json.dumps({"options": options, "converter_version": CONVERTER_VERSION,
                                   "capslight": __version__}, sort_keys=True, default=str).encode())
    for n in names:
        h.update(json.dumps([n, sha256_file(images / n)]).encode())
    return h.hexdigest()


def choose_val_scenes(scenes: list[str], val_scenes: tuple[str, ...] | None, val_fraction: float | None,
                      seed: int = 0) -> list[str]:
    """The validation scenes: ``val_scenes`` (each must be one of ``scenes``), or a seeded ``val_fraction`` of all
    scenes (at least one when the fraction is above 0 and there are two scenes or more). Drawn from every scene
    folder, not only those that build, so a failing scene does not move another scene between the splits."""
    if val_scenes is not None and val_fraction is not None:
        raise CorpusError("give val_scenes=a,b or val_fraction=f, not both")
    if val_scenes is not None:
        unknown = [s for s in val_scenes if s not in scenes]
        if unknown:
            raise CorpusError(f"val_scenes: no scene folder {', '.join(unknown)} under the root (scenes: "
                              f"{', '.join(scenes)})")
        if len(set(val_scenes)) == len(scenes):
            raise CorpusError(f"val_scenes={','.join(val_scenes)} names every scene: none is left to train on")
        return sorted(set(val_scenes))
    f = 0.2 if val_fraction is None else val_fraction
    if not 0 <= f < 1:
        raise CorpusError(f"val_fraction={f} must be in [0, 1)")
    n = int(round(f * len(scenes)))
    if f > 0 and len(scenes) >= 2:
        n = min(max(n, 1), len(scenes) - 1)
    rng = np.random.default_rng(seed)
    return sorted(scenes[i] for i in rng.choice(len(scenes), n, replace=False)) if n else []


# -- the output folder -------------------------------------------------------------------------------------------------
def _read_state(out: Path) -> dict[str, Any]:
    """The marker of an earlier corpus build in ``out``, or a fresh state when ``out`` is new or empty. Raises
    :class:`CorpusError`, having deleted nothing, when ``out`` holds anything else."""
    if out.exists() and not out.is_dir():
        raise CorpusError(f"out={out} exists and is not a folder")
    fresh = {"command": "capslight-data corpus", "scenes": {}, "placed": []}
    if not out.is_dir() or not any(out.iterdir()):
        return fresh
    try:
        state = json.loads((out / MARKER).read_text())
        if state.get("command") != "capslight-data corpus":
            raise ValueError(state.get("command"))
    except (OSError, ValueError, AttributeError):
        raise CorpusError(f"out={out} is not empty and has no readable {MARKER} of an earlier capslight-data corpus "
                          "run; nothing was touched (choose a new folder)") from None
    # Whatever sits in train/ or val/ is trained or validated on: a file this command did not place is refused.
    placed = set(state.get("placed") or [])
    foreign = [p.relative_to(out).as_posix() for split in SPLITS if (out / split).is_dir()
               for p in sorted((out / split).iterdir()) if p.relative_to(out).as_posix() not in placed]
    if foreign:
        shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5 else "")
        raise CorpusError(f"out={out} holds {len(foreign)} file(s) in train/ or val/ that capslight-data corpus did "
                          f"not place ({shown}); they would be trained on: move them away (nothing was deleted)")
    return {**fresh, **state}


def _write_state(out: Path, state: dict[str, Any]) -> None:
    tmp = out / (MARKER + ".tmp")
    tmp.write_text(json.dumps(state, indent=1, sort_keys=True))
    tmp.replace(out / MARKER)


def _place(src: Path, dst: Path) -> None:
    """``dst`` becomes ``src``'s content: a hard link (no second copy of the pixels), a copy where links fail.

    No temporary name: ``dst`` is listed in the marker before it is written, so a copy cut short is a file the
    next run vouches for and removes, where a stray temporary file would be refused as foreign."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    if dst.exists() or dst.is_symlink():
        dst.unlink()
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


# -- the build ---------------------------------------------------------------------------------------------------------
def _build_scene(name: str, images: Path, out: Path, options: dict[str, Any], progress: bool,
                 verbose: bool) -> dict[str, Any]:
    """One scene through photos_to_shards into ``out/scenes/<name>`` (all pairs to its train/: the corpus splits
    by scene), then every shard through the check; raises on any failure."""
    from capslight.data.check import check_shard
    from capslight.data.photos import photos_to_shards

    dst = out / "scenes" / name
    s = photos_to_shards(images, dst, scene=name, val_fraction=0.0, overwrite=dst.exists(), progress=progress,
                         verbose=verbose, **options)
    problems = [f"{Path(p).name} [{k}] {m}" for p in s["shards"]["train"] for k, m in check_shard(p)]
    if problems:
        raise CorpusError(f"its shards fail capslight-data check: {'; '.join(problems[:5])}"
                          + (f" and {len(problems) - 5} more" if len(problems) > 5 else ""))
    return s


def build_corpus(
    root: str | Path,
    out: str | Path,
    val_scenes: tuple[str, ...] | None = None,
    val_fraction: float | None = None,
    split_seed: int = 0,
    progress: bool = True,
    verbose: bool = False,
    log=print,
    **photos_options: Any,
) -> dict[str, Any]:
    """The corpus command (module docstring). ``photos_options``: keys of :data:`PHOTOS_KEYS`, passed to
    :func:`capslight.data.photos.photos_to_shards` for every scene. Returns the summary also written to
    ``out/summary.json``: ``{"scenes": [row per scene], "totals", "val_scenes", "failed", "seconds", ...}`` where
    a row is ``{"scene", "split", "status" ("built"|"kept"|"failed"), "photos", "registered", "points3d",
    "pairs", "error", "seconds", ...}``.
    """
    from capslight.data.photos import list_images

    t0 = time.time()
    root, out = Path(root), Path(out)
    unknown = sorted(set(photos_options) - set(PHOTOS_KEYS))
    if unknown:
        raise CorpusError(f"unknown photos option(s) {', '.join(unknown)} (known: {', '.join(PHOTOS_KEYS)})")
    r, o = root.resolve(), out.resolve()
    if r == o or o.is_relative_to(r) or r.is_relative_to(o):
        raise CorpusError(f"out={out} and root={root} must not contain each other (out/ would be read as a scene, "
                          "or the photos would sit among the shards)")
    scenes = find_scenes(root)
    val = set(choose_val_scenes(list(scenes), val_scenes, val_fraction, split_seed))
    state = _read_state(out)
    out.mkdir(parents=True, exist_ok=True)
    _write_state(out, state)  # claims the folder before anything else is written

    rows: list[dict[str, Any]] = []
    for name, images in scenes.items():
        t1 = time.time()
        split = "val" if name in val else "train"
        row: dict[str, Any] = {"scene": name, "split": split, "images": str(images), "photos": 0, "registered": 0,
                               "points3d": 0, "pairs": 0, "error": None}
        try:
            names = list_images(images)
            row["photos"] = len(names)
            fp = scene_fingerprint(images, names, photos_options)
            old = state["scenes"].get(name) or {}
            summary_path = out / "scenes" / name / "summary.json"
            if old.get("fingerprint") == fp and old.get("status") == "ok" and summary_path.is_file():
                s = json.loads(summary_path.read_text())
                if all(Path(p).is_file() for p in s["shards"]["train"]):
                    row["status"] = "kept"
                else:
                    s = None
            else:
                s = None
            if s is None:
                log(f"[corpus] scene {name}: {len(names)} photos -> SfM")
                state["scenes"][name] = {"fingerprint": fp, "status": "building"}
                _write_state(out, state)
                s = _build_scene(name, images, out, photos_options, progress, verbose)
                row["status"] = "built"
            state["scenes"][name] = {"fingerprint": fp, "status": "ok"}
            row.update(registered=s["registered"], points3d=s["points3d"],
                       pairs=s["pairs"]["train"] + s["pairs"]["val"], unregistered=s["unregistered"],
                       mean_reprojection_error_px=s["mean_reprojection_error_px"], shards=s["shards"]["train"])
        except Exception as e:  # noqa: BLE001 - pycolmap, h5py, OpenCV raise their own kinds: one scene's
            # failure, whatever it is, is named and must not stop the others
            row.update(status="failed", error=f"{type(e).__name__}: {e}")
            state["scenes"][name] = {**(state["scenes"].get(name) or {}), "status": "failed", "error": row["error"]}
            log(f"[corpus] scene {name} FAILED: {row['error']}")
        row["seconds"] = round(time.time() - t1, 1)
        rows.append(row)
        _write_state(out, state)

    # Place the shards: first remove every link an earlier run placed (they are ours, the marker lists them), so a
    # scene that moved split, failed or left the root no longer feeds training.
    for rel in state["placed"]:
        p = out / rel
        if p.is_file() or p.is_symlink():
            p.unlink()
    state["placed"] = []
    _write_state(out, state)
    for row in rows:
        if row["status"] == "failed":
            continue
        placed = []
        for shard in row["shards"]:
            rel = f"{row['split']}/{Path(shard).name}"
            state["placed"].append(rel)
            _write_state(out, state)  # listed before it exists: an interrupted run still vouches for it
            _place(Path(shard), out / rel)
            placed.append(str(out / rel))
        row["shards"] = placed
    for split in SPLITS:
        (out / split).mkdir(exist_ok=True)

    ok = [r for r in rows if r["status"] != "failed"]
    failed = {r["scene"]: r["error"] for r in rows if r["status"] == "failed"}
    totals = {k: sum(r[k] for r in ok) for k in ("photos", "registered", "points3d", "pairs")}
    by_split = {sp: {"scenes": [r["scene"] for r in ok if r["split"] == sp],
                     "pairs": sum(r["pairs"] for r in ok if r["split"] == sp)} for sp in SPLITS}
    stale = sorted(set(state["scenes"]) - set(scenes))
    summary = {"root": str(root), "out": str(out), "val_scenes": sorted(val), "splits": by_split, "scenes": rows,
               "totals": totals, "failed": failed, "stale_scene_builds": stale, "options": photos_options,
               "seconds": round(time.time() - t0, 1)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    (out / "summary.md").write_text(format_table(summary) + "\n")
    state["last_summary"] = "summary.json"
    _write_state(out, state)
    return summary


def format_table(s: dict[str, Any]) -> str:
    """The markdown table of a :func:`build_corpus` summary (also ``out/summary.md``)."""
    lines = ["| scene | split | photos | registered | 3D points | pairs | status |",
             "|---|---|---:|---:|---:|---:|---|"]
    for r in s["scenes"]:
        status = r["status"] if r["status"] != "failed" else f"FAILED: {r['error']}"
        lines.append(f"| {r['scene']} | {r['split']} | {r['photos']} | {r['registered']} | {r['points3d']} | "
                     f"{r['pairs']} | {status} ({r['seconds']} s) |")
    t = s["totals"]
    n_ok = len(s["scenes"]) - len(s["failed"])
    lines.append(f"| **total** ({n_ok} of {len(s['scenes'])} scenes) | | {t['photos']} | {t['registered']} | "
                 f"{t['points3d']} | {t['pairs']} | {s['seconds']} s |")
    sp = s["splits"]
    lines.append("")
    lines.append(f"train: {len(sp['train']['scenes'])} scene(s), {sp['train']['pairs']} pairs; val: "
                 f"{', '.join(sp['val']['scenes']) or 'none'} ({sp['val']['pairs']} pairs)")
    return "\n".join(lines)


# -- the manifest ------------------------------------------------------------------------------------------------------
def load_manifest(path: str | Path) -> dict[str, Any]:
    """A corpus manifest (YAML): ``{"format": MANIFEST_FORMAT, "version": 1, "prepare": {"max_side", "quality"},
    "sources": {repo: {"commit", "licence", ...}}, "scenes": {scene: {"source": repo, "images": [{"file", "path",
    "source_sha256", "sha256"}]}}}``. Raises :class:`CorpusError` naming the first malformed entry."""
    import yaml

    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as e:
        raise CorpusError(f"manifest={path}: cannot be read ({e})") from None
    if not isinstance(doc, dict) or doc.get("format") != MANIFEST_FORMAT:
        raise CorpusError(f"manifest={path}: not a {MANIFEST_FORMAT} file")
    sources = doc.get("sources") or {}
    for scene, sc in (doc.get("scenes") or {}).items():
        if sc.get("source") not in sources:
            raise CorpusError(f"manifest={path}: scene {scene}: source {sc.get('source')!r} is not under sources:")
        for i, im in enumerate(sc.get("images") or []):
            missing = [k for k in ("file", "path", "source_sha256", "sha256") if not im.get(k)]
            if missing:
                raise CorpusError(f"manifest={path}: scene {scene} image {i}: missing {', '.join(missing)}")
    if not doc.get("scenes"):
        raise CorpusError(f"manifest={path}: no scenes")
    return doc


def _scene_file(root: Path, scene: str, file: str) -> Path:
    return root / scene / "images" / file


def verify_root(manifest: str | Path | dict, root: str | Path) -> list[str]:
    """Problems of a corpus root against its manifest: each missing file, each sha256 mismatch, each image file
    the manifest does not list (it would be trained on). Empty when the root is the manifest's corpus."""
    from capslight.data.photos import IMAGE_EXTENSIONS

    doc = manifest if isinstance(manifest, dict) else load_manifest(manifest)
    root = Path(root)
    problems = []
    for scene, sc in doc["scenes"].items():
        listed = set()
        for im in sc["images"]:
            p = _scene_file(root, scene, im["file"])
            listed.add(im["file"])
            if not p.is_file():
                problems.append(f"{p}: missing")
            elif (h := sha256_file(p)) != im["sha256"]:
                problems.append(f"{p}: sha256 {h} is not the manifest's {im['sha256']}")
        folder = root / scene / "images"
        if folder.is_dir():
            extra = sorted(p.name for p in folder.iterdir() if p.suffix.lower() in IMAGE_EXTENSIONS
                           and p.name not in listed)
            problems += [f"{folder / e}: not in the manifest" for e in extra]
    return problems


def build_root(manifest: str | Path | dict, sources: str | Path, root: str | Path) -> dict[str, Any]:
    """Rebuild a corpus root from a manifest: ``sources/<owner>/<name>/`` is a checkout of each source repository
    at its commit (a person's step, ``docs/real-corpus.md``). Each source file's sha256 is verified before it is
    prepared (:func:`prepare_image` with the manifest's settings) into ``root/<scene>/images/<file>``, and the
    prepared bytes' sha256 after. A file already in the root with the manifest's sha256 is kept. Returns
    ``{"written", "kept", "problems": [...]}``; a mismatch is named there and its file is not written (a
    prepared-hash mismatch usually means another Pillow version than the manifest's)."""
    doc = manifest if isinstance(manifest, dict) else load_manifest(manifest)
    sources, root = Path(sources), Path(root)
    prep = doc.get("prepare") or {}
    max_side, quality = int(prep.get("max_side", 1024)), int(prep.get("quality", 92))
    written = kept = 0
    problems = []
    for scene, sc in doc["scenes"].items():
        repo = sources / sc["source"]
        for im in sc["images"]:
            dst = _scene_file(root, scene, im["file"])
            if dst.is_file() and sha256_file(dst) == im["sha256"]:
                kept += 1
                continue
            if dst.exists():
                problems.append(f"{dst}: already there with another sha256 (not replaced: move it away)")
                continue
            src = repo / im["path"]
            if not src.is_file():
                problems.append(f"{src}: missing (check out {sc['source']} at "
                                f"{doc['sources'][sc['source']].get('commit')} under {sources})")
                continue
            data = src.read_bytes()
            if (h := sha256_bytes(data)) != im["source_sha256"]:
                problems.append(f"{src}: source sha256 {h} is not the manifest's {im['source_sha256']}")
                continue
            out = prepare_image(data, max_side, quality)
            if (h := sha256_bytes(out)) != im["sha256"]:
                problems.append(f"{dst}: prepared sha256 {h} is not the manifest's {im['sha256']} (Pillow "
                                f"{_pillow()} here, {prep.get('pillow', '?')} in the manifest)")
                continue
            dst.parent.mkdir(parents=True, exist_ok=True)
            tmp = dst.with_name(dst.name + ".tmp")
            tmp.write_bytes(out)
            tmp.replace(dst)
            written += 1
    return {"written": written, "kept": kept, "problems": problems}


def _pillow() -> str:
    import PIL

    return PIL.__version__


# -- the commands ------------------------------------------------------------------------------------------------------
def corpus_main(a: dict[str, Any]) -> int:
    """``capslight-data corpus`` (keys as parsed by :mod:`capslight.data.cli`). Exit 0 when at least one scene was
    built (failures named on stderr; ``strict=true``: exit 1 if any failed), 1 when none was."""
    opts = {k: a[k] for k in PHOTOS_KEYS if k != "num_keypoints"}
    opts["num_keypoints"] = a["keypoints"]
    s = build_corpus(a["root"], a["out"], val_scenes=a["val_scenes"], val_fraction=a["val_fraction"],
                     split_seed=a["split_seed"], verbose=a["verbose"], **opts)
    print(format_table(s))
    print(f"-> {s['out']} (data.root={s['out']}); summary: {Path(s['out']) / 'summary.json'}, summary.md")
    if s["stale_scene_builds"]:
        print(f"note: out/scenes holds builds of scene(s) no longer under the root, not placed: "
              f"{', '.join(s['stale_scene_builds'])}")
    if not s["splits"]["val"]["scenes"]:
        print("warning: no validation scene was built (out/val/ is empty)", file=sys.stderr)
    if s["failed"]:
        for name, err in s["failed"].items():
            print(f"FAILED scene {name}: {err}", file=sys.stderr)
        print(f"{len(s['failed'])} of {len(s['scenes'])} scene(s) failed: {', '.join(s['failed'])}", file=sys.stderr)
    n_ok = len(s["scenes"]) - len(s["failed"])
    if n_ok == 0:
        print("capslight-data corpus: error: no scene was built", file=sys.stderr)
        return 1
    return 1 if (a["strict"] and s["failed"]) else 0


def corpus_root_main(a: dict[str, Any]) -> int:
    """``capslight-data corpus-root``: rebuild (or, ``verify_only``, check) a corpus root from a manifest."""
    doc = load_manifest(a["manifest"])
    n = sum(len(sc["images"]) for sc in doc["scenes"].values())
    if not a["verify_only"]:
        if a["sources"] is None:
            raise CorpusError("corpus-root: sources=DIR (checkouts of the manifest's repositories) is required "
                              "unless verify_only=true")
        r = build_root(doc, a["sources"], a["root"])
        print(f"{r['written']} image(s) prepared, {r['kept']} kept (already right) of {n} in "
              f"{len(doc['scenes'])} scene(s) -> {a['root']}")
        for p in r["problems"]:
            print(f"MISMATCH {p}", file=sys.stderr)
    problems = verify_root(doc, a["root"])
    for p in problems:
        print(f"BAD {p}", file=sys.stderr)
    if problems:
        print(f"{len(problems)} problem(s) in {a['root']} against {a['manifest']}", file=sys.stderr)
        return 1
    print(f"{a['root']}: all {n} image(s) of {len(doc['scenes'])} scene(s) match {a['manifest']}")
    return 0
