"""The build of the embedded dataset: pairs of rendered views into shards, resumable, locked, with a manifest.

A shard (:func:`build_synth_shard`) renders scenes (:mod:`~capslight.data.synth.scene`,
:mod:`~capslight.data.synth.render`) until it holds its pairs: six views per scene, about a third of them near an
earlier one so that narrow baselines are common too; per view, illumination (light direction, ambient level), gain,
gamma, colour tint, blur and noise change, and a pair is kept when its relative rotation is at most
``max_rotation_deg`` (60) and its two views overlap by at least ``min_overlap`` (:func:`pair_overlap`). Train, val and
test use disjoint textures. Every shard is a pure function of ``(seed, split, shard index)`` and the options, so an
interrupted build resumes by skipping finished shards and still yields the same dataset.

:func:`build_synth_dataset` follows the rules of :mod:`capslight.data.shard_build`: each shard carries its
fingerprint, the folder is marked ``.building`` while the build runs and gets the manifest ``.complete`` (every shard
with its fingerprint) last, readers refuse the shards of a folder without it, and a rebuild removes the synth shards
it no longer produces (never another file). A build holds a lock on ``out/.lock``: a second build into the folder
refuses, naming the holder. :func:`synth_main` is ``capslight-data synth``.

Generator levers (:class:`SynthOptions`, conf/research/lever/synth_*.yaml), each off by default so that the default dataset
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

import itertools
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from capslight.data.folder_lock import exclusive_lock
from capslight.data.shard_build import (
    MANIFEST,
    Owner,
    begin_manifest_build,
    fingerprint,
    finish_manifest_build,
    is_finished,
    remove_stale,
    shard_path,
)
from capslight.data.shards import FORMAT_VERSION, ShardReader, ShardWriter, rotation_angle_deg
from capslight.data.synth.render import apply_photometric, render_view
from capslight.data.synth.scene import roll_and_zoom, sample_camera, sample_scene
from capslight.data.synth.textures import SPLIT_ID, SPLIT_PHOTOS, TEXTURE_MODES, procedural_names
from capslight.geometry import relative_pose, warp_depth
from capslight.keypoints.sift import detect_sift

__all__ = [
    "GENERATOR_VERSION",
    "LOCK_FILE",
    "SynthOptions",
    "pair_overlap",
    "build_synth_shard",
    "build_synth_dataset",
    "synth_main",
]

GENERATOR_VERSION = 2
_LEVER_TAG = 1  # the levers' random stream: SeedSequence([seed, split, shard, 1]), apart from the scene stream
_SOURCE = "capslight-synth"  # the shards' ``source`` attribute: which shards a rebuild may remove
_OWNER = Owner("source", _SOURCE, strict=False)
_MIN_SIZE = 32  # smaller renders have too few pixels for the overlap test and SIFT to give pairs
LOCK_FILE = ".lock"  # in the output folder; held (flock) by the build that writes the folder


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


def pair_overlap(depth0, K0, T0, depth1, K1, T1, stride: int = 4, rel_tol: float = 0.02) -> float:
    """Fraction of depth-valid pixels of view 0 (on a ``stride`` grid) that are visible in view 1.

    ``depth0``, ``depth1``: z-depth ``(H, W)`` (0: no surface); ``K0``, ``K1``: ``(3, 3)``; ``T0``, ``T1``:
    world-to-camera ``(4, 4)``.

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
    """Render scenes until ``num_pairs`` pairs are collected and write them to one shard at ``path``.

    ``image_size``: ``(H, W)`` of the renders; ``on_pair`` is called after each pair is written (progress
    reporting); ``extra_attrs`` are added to the shard's attributes (the build's fingerprint and manifest);
    ``options``: the generator levers (:class:`SynthOptions`; None: all off). Non-default options are recorded in
    the attribute ``generator_options`` (JSON), the texture pool in ``photos`` and ``procedural_textures``. Returns
    ``{"pairs", "images", "scenes", "rotation_deg" (each pair's, degrees)}``.
    """
    if split not in SPLIT_PHOTOS:
        raise ValueError(f"split must be one of {tuple(SPLIT_PHOTOS)}; got {split!r}")
    opts = options or SynthOptions()
    photos, procedural = opts.sources(split)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), SPLIT_ID[split], int(shard_index)]))
    lever_rng = np.random.default_rng(np.random.SeedSequence([int(seed), SPLIT_ID[split], int(shard_index),
                                                              _LEVER_TAG]))
    roll_on = opts.max_inplane_deg > 0
    zoom_on = opts.scale_range != (1.0, 1.0)
    expose_on = opts.exposure_range != (1.0, 1.0)
    attrs = {"source": _SOURCE, "generator_version": GENERATOR_VERSION, "split": split,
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
                    img = apply_photometric(rng, lin if exposure is None else lin * exposure)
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
    with exclusive_lock(out / LOCK_FILE, f"out={out} is being built by another capslight-data synth"):
        begin_manifest_build(out, "capslight-data synth")
        jobs = []
        for split, n in splits.items():
            n_shards = -(-int(n) // pairs_per_shard)
            for k in range(n_shards):
                quota = min(pairs_per_shard, int(n) - k * pairs_per_shard)
                jobs.append(_Job(shard_path(out / split, split, k), split, quota, seed, k, (h, w), num_keypoints,
                                 photometric, opts))
        t0 = time.perf_counter()
        todo = [job for job in jobs if not is_finished(job.path, _job_fingerprint(job), _OWNER)]
        skipped = len(jobs) - len(todo)
        bar = tqdm(total=sum(j.quota for j in todo), unit="pair", desc=f"synth -> {out}", disable=not progress)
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
        keep = {job.path for job in jobs}
        # every split's folder, built this time or not: a synth shard there that this build does not list goes
        removed = remove_stale((p for split in SPLIT_PHOTOS for p in sorted((out / split).glob("*.h5"))
                                if p not in keep), _OWNER)
        summary = _summarise(splits, [job.path for job in jobs], opts)
        summary.update(seed=seed, image_size=[h, w], seconds=round(time.perf_counter() - t0, 1),
                       shards_skipped=skipped, shards_removed=removed, generator_version=GENERATOR_VERSION)
        if opts.changed():
            summary["generator_options"] = opts.changed()
        finish_manifest_build(out, {f"{j.split}/{j.path.name}": _job_fingerprint(j) for j in jobs}, **summary)
        return summary




class _Job(NamedTuple):
    """One shard of a build: where it goes and everything its content is a pure function of."""

    path: Path
    split: str
    quota: int  # pairs
    seed: int
    shard_index: int
    image_size: tuple[int, int]
    num_keypoints: int
    photometric: bool
    options: SynthOptions


def _job_fingerprint(job: _Job) -> str:
    """sha256 of everything a synth shard is a pure function of (its content is determined by these)."""
    doc = {"generator_version": GENERATOR_VERSION, "format_version": FORMAT_VERSION, "split": job.split,
           "pairs": int(job.quota), "seed": int(job.seed), "shard_index": int(job.shard_index),
           "image_size": [int(v) for v in job.image_size], "num_keypoints": int(job.num_keypoints),
           "photometric": bool(job.photometric), "photos": list(SPLIT_PHOTOS[job.split])}
    if job.options.changed():  # only then: the default build keeps its fingerprints (its finished shards stay valid)
        doc["options"] = job.options.changed()
    return fingerprint(doc)


def _run_job(job: _Job, q=None, on_pair=None) -> dict:
    """Build one shard; progress goes to the queue ``q`` (a pool worker) or the callback ``on_pair``."""
    if q is not None:
        on_pair = lambda: q.put(1)  # noqa: E731 - progress from a pool worker
    return build_synth_shard(job.path, job.split, job.quota, job.seed, job.shard_index, image_size=job.image_size,
                             num_keypoints=job.num_keypoints, photometric=job.photometric, on_pair=on_pair,
                             options=job.options,
                             extra_attrs={"fingerprint": _job_fingerprint(job), "manifest": f"../{MANIFEST}"})


def _summarise(splits: dict[str, int], shards: list[Path], opts: SynthOptions) -> dict:
    """Per split: pairs, images, shards, rotation min/median/max (degrees) and the texture sources."""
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


def synth_main(a: dict[str, Any]) -> int:
    """``capslight-data synth`` (keys as parsed by :mod:`capslight.data.cli`): build, then print the summary."""
    small = max(a["pairs"] // 10, 8)
    counts = {"train": a["pairs"], "val": a["val_pairs"] or small, "test": a["test_pairs"] or small}
    unknown = [n for n in a["splits"] if n not in counts]
    if unknown:
        raise ValueError(f"splits: unknown split(s) {unknown} (known: {', '.join(counts)})")
    splits = {n: counts[n] for n in a["splits"]}
    opts = SynthOptions(max_inplane_deg=a["inplane_deg"], scale_range=a["scale_range"],
                        exposure_range=a["exposure_range"], textures=a["textures"],
                        max_pairs_per_scene=a["pairs_per_scene"])  # ValueError (exit 1) names a bad one
    s = build_synth_dataset(a["out"], seed=a["seed"], image_size=(a["height"], a["width"]), splits=splits,
                            pairs_per_shard=a["pairs_per_shard"], num_keypoints=a["keypoints"],
                            photometric=a["photometric"], workers=a["workers"], options=opts)
    for split, v in s["splits"].items():
        rd = v["rotation_deg"]
        print(f"{split:5s}: {v['pairs']:5d} pairs, {v['images']:5d} images, {v['shards']} shard(s), rotation "
              f"{rd['min']:.1f}/{rd['median']:.1f}/{rd['max']:.1f} deg (min/median/max), photos "
              f"{', '.join(v['photos'])}")
    if s.get("generator_options"):
        print(f"generator options: {s['generator_options']}")
    print(f"built in {s['seconds']} s ({s['shards_skipped']} shard(s) kept from an earlier run) -> {a['out']}")
    return 0
