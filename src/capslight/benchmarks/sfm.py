"""Structure-from-motion with our features through pycolmap (the ETH local-features benchmark's columns).

Pipeline: features of every image -> a COLMAP database (``pycolmap.import_images`` makes cameras/frames; one
SIMPLE_RADIAL camera per image, as for internet photos), our keypoints (shifted by +0.5 px: COLMAP's origin is
the top-left *corner*), mutual-NN matches of all pairs (no ratio test, as in the paper's Tab. 3; or the
matcher's: ``matcher=caps_soft`` predicts points, which :func:`merge_point_matches` turns into keypoints),
``pycolmap.verify_matches`` (geometric verification), ``pycolmap.incremental_mapping``. Reported for the largest
model: registered images, 3D points, observations, mean track length, mean reprojection error. Given a
ground-truth COLMAP model, the reconstruction is Sim(3)-aligned to it by camera centres
(``pycolmap.align_reconstruction_to_locations``, RANSAC), refined with ``pycolmap.estimate_sim3d`` on centres
plus points along the viewing directions, and camera rotation / centre errors are reported.
"""

from __future__ import annotations

import itertools
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from capslight.benchmarks.base import BenchmarkConfig, MethodBenchmark, markdown_table, register_benchmark
from capslight.benchmarks.cache import NullCache
from capslight.benchmarks.metrics import rotation_error_deg
from capslight.features.matcher_registry import pair_match_array
from capslight.features.nearest_neighbours import PointMatches
from capslight.features.soft_matching import best_per_target, nearest_points
from capslight.image import list_images, read_image

__all__ = ["SfmConfig", "Sfm", "run_sfm", "reconstruction_stats", "compare_to_gt", "merge_point_matches"]


def reconstruction_stats(rec) -> dict:
    """ETH benchmark columns of a ``pycolmap.Reconstruction``."""
    return {
        "registered_images": int(rec.num_reg_images()),
        "points3D": int(rec.num_points3D()),
        "observations": int(rec.compute_num_observations()),
        "mean_track_length": float(rec.compute_mean_track_length()),
        "mean_reprojection_error": float(rec.compute_mean_reprojection_error()),
    }


def compare_to_gt(rec, gt_path: str | Path, max_center_error: float = 0.1) -> dict:
    """Sim(3)-align ``rec`` to the ground-truth model by camera centres, then per-image errors.

    Returns mean/median rotation error (degrees) and centre error (units of the ground truth) over the images
    registered in both, or ``{"aligned": False}`` when no alignment was found. The reconstruction is modified.
    """
    import pycolmap


    gt = pycolmap.Reconstruction(str(gt_path))
    gt_by_name = {im.name: im for im in gt.images.values()}
    names, locs = [], []
    for im in rec.images.values():
        if im.has_pose and im.name in gt_by_name:
            names.append(im.name)
            locs.append(gt_by_name[im.name].projection_center())
    if len(names) < 3:
        return {"aligned": False, "common_images": len(names)}
    ropts = pycolmap.RANSACOptions()
    # the inlier threshold is in the ground truth's units; scale it by the scene's extent
    extent = float(np.linalg.norm(np.ptp(np.array(locs), axis=0)))
    ropts.max_error = max_center_error * max(extent, 1e-9)
    sim = pycolmap.align_reconstruction_to_locations(rec, names, np.array(locs, np.float64), 3, ropts)
    if sim is None:
        return {"aligned": False, "common_images": len(names)}
    rec.transform(sim)
    # Centres alone leave the rotation about a (near-)collinear camera path free (a facade strip of views):
    # refine with points one scene extent along each viewing direction, which pins the orientation too.
    src = [rec.find_image_with_name(n) for n in names]
    tgt = [gt_by_name[n] for n in names]
    pts_src = np.concatenate([[i.projection_center() for i in src],
                              [i.projection_center() + extent * i.viewing_direction() for i in src]])
    pts_tgt = np.concatenate([[i.projection_center() for i in tgt],
                              [i.projection_center() + extent * i.viewing_direction() for i in tgt]])
    refine = pycolmap.estimate_sim3d(pts_src, pts_tgt)
    if refine is not None:
        rec.transform(refine)
        sim = refine * sim
    err_R, err_c = [], []
    for name in names:
        im, g = rec.find_image_with_name(name), gt_by_name[name]
        err_R.append(rotation_error_deg(g.cam_from_world().rotation.matrix(), im.cam_from_world().rotation.matrix()))
        err_c.append(float(np.linalg.norm(im.projection_center() - g.projection_center())))
    return {"aligned": True, "common_images": len(names), "scale": float(sim.scale),
            "rotation_error_deg_mean": float(np.mean(err_R)), "rotation_error_deg_median": float(np.median(err_R)),
            "center_error_mean": float(np.mean(err_c)), "center_error_median": float(np.median(err_c))}


def merge_point_matches(keypoints: dict[str, np.ndarray], point_matches: dict[tuple[str, str], np.ndarray],
                        merge_px: float = 2.0) -> tuple[dict[str, np.ndarray], dict[tuple[str, str], np.ndarray]]:
    """Keypoints and keypoint matches for COLMAP from point matches (``matcher=caps_soft``).

    ``keypoints``: ``{image: (N, 2)}`` the detected keypoints; ``point_matches``: ``{(a, b): (M, 4)}``
    (:meth:`~capslight.features.nearest_neighbours.PointMatches.to_array`: keypoints of ``a`` to predicted points
    of ``b``).
    A predicted point of image ``b`` within ``merge_px`` of one of ``b``'s own keypoints becomes that keypoint (so
    tracks run on through the pairs where ``b``'s keypoints are the queries); the others, of all pairs into ``b``,
    are quantised to a grid of ``merge_px`` cells, one new keypoint per cell at the mean of its points (appended
    after the detected ones), so that predictions of one scene point from several images meet. A keypoint of
    ``b`` predicted by two queries of one pair keeps the match of lower sigma (COLMAP's tracks need each keypoint
    matched once per pair). Returns ``({image: (N + K, 2)}, {(a, b): (M', 2) int64 indices})``.
    """
    if not merge_px > 0:
        raise ValueError(f"benchmark.merge_px={merge_px} must be > 0")
    pms = {ab: PointMatches.from_array(a) for ab, a in point_matches.items()}
    for a, b in pms:
        for n in (a, b):
            if n not in keypoints:
                raise ValueError(f"point matches of pair ({a}, {b}) but no keypoints of image {n!r}")
    out_kp = {n: np.asarray(k, np.float32).reshape(-1, 2) for n, k in keypoints.items()}
    target: dict[tuple[str, str], np.ndarray] = {}
    for n in keypoints:
        into = [ab for ab in pms if ab[1] == n]
        if not into:
            continue
        pts = np.concatenate([pms[ab].xy1 for ab in into]).reshape(-1, 2)
        base = out_kp[n]
        near, dist = nearest_points(pts, base)
        assign = np.where(dist <= merge_px, near, -1)
        rest = np.flatnonzero(assign < 0)
        if len(rest):
            cells = np.floor(pts[rest] / merge_px).astype(np.int64)
            uniq, inv = np.unique(cells, axis=0, return_inverse=True)
            inv = inv.reshape(-1)
            sums = np.zeros((len(uniq), 2))
            np.add.at(sums, inv, pts[rest].astype(np.float64))
            new = (sums / np.bincount(inv, minlength=len(uniq))[:, None]).astype(np.float32)
            assign[rest] = len(base) + inv
            out_kp[n] = np.concatenate([base, new])
        off = 0
        for ab in into:
            target[ab] = assign[off : off + len(pms[ab])]
            off += len(pms[ab])
    out_m = {}
    for ab, pm in pms.items():
        j = target.get(ab, np.zeros(0, np.int64))
        keep = best_per_target(j, pm.sigma)
        out_m[ab] = np.stack([pm.query[keep], j[keep]], 1).astype(np.int64).reshape(-1, 2)
    return out_kp, out_m


def run_sfm(image_dir: str | Path, method, *, work_dir: str | Path | None = None, match_kwargs=None, cache=None,
            gt_model: str | Path | None = None, min_num_matches: int = 15, progress: bool = True,
            num_threads: int = 2, camera_model: str = "SIMPLE_RADIAL", seed: int | None = 0,
            merge_px: float = 2.0, num_seeds: int = 1, max_runtime_s: int | None = None) -> dict:
    """Reconstruct ``image_dir`` with ``method``'s features; returns the stats dict (see the module docstring).

    ``work_dir`` keeps ``database.db`` and ``sparse/`` (default: a temporary folder, removed afterwards).
    ``seed`` fixes COLMAP's random numbers (the verification RANSAC's ``random_seed`` and the mapper's
    ``IncrementalPipelineOptions.random_seed``, which COLMAP hands to its mapper and triangulator) and maps on
    one thread (``num_threads`` then applies to unseeded runs only), so the same matches give the same
    reconstruction; ``None``: COLMAP's default, a new seed each run. ``merge_px``: how a point matcher's
    (``caps_soft``) predicted points become keypoints (:func:`merge_point_matches`).

    ``num_seeds`` > 1 verifies and maps the same matches again at the seeds ``seed + 1, ..., seed + num_seeds - 1``
    (each from its own copy of the database, in ``work_dir/seed<s>/``): ten photos give anywhere from 2 to 10
    registered images for the same matches depending on the seed, so one seed does not rank two methods. The
    top-level numbers stay the first seed's; ``"seeds"`` lists every seed's and ``"over_seeds"`` their mean.
    ``max_runtime_s`` caps each mapping's time (COLMAP's ``max_runtime_seconds``: it keeps the model it has);
    ``mapping_s`` says how long each mapping took and ``time_limited`` whether it hit the cap.
    """
    import pycolmap

    if seed is not None and seed < 0:
        raise ValueError(f"benchmark.seed={seed} must be >= 0 (or null: COLMAP's random seed)")
    if num_seeds < 1:
        raise ValueError(f"benchmark.num_seeds={num_seeds} must be >= 1")
    if num_seeds > 1 and seed is None:
        raise ValueError(f"benchmark.num_seeds={num_seeds} needs a benchmark.seed to count from (got null: "
                         "unseeded runs do not repeat, so their spread over seeds cannot be named)")
    if max_runtime_s is not None and not (float(max_runtime_s).is_integer() and max_runtime_s >= 1):
        raise ValueError(f"benchmark.max_runtime_s={max_runtime_s} must be a whole number of seconds >= 1 (COLMAP's "
                         "max_runtime_seconds), or null: no time limit")
    image_dir = Path(image_dir)
    names = list_images(image_dir, min_count=2, purpose="SfM")
    cache = cache or NullCache()
    match_kwargs = dict(match_kwargs or {})
    tmp = None
    if work_dir is None:
        tmp = tempfile.mkdtemp(prefix="capslight_sfm_")
        work_dir = tmp
    work_dir = Path(work_dir)
    work_dir.mkdir(parents=True, exist_ok=True)
    db_path = work_dir / "database.db"
    if db_path.exists():
        db_path.unlink()
    try:
        feats = {n: cache.features(n, lambda n=n: method.extract(read_image(image_dir / n)), source=image_dir / n)
                 for n in tqdm(names, desc=f"sfm/{method.name} features", disable=not progress)}
        opts = pycolmap.ImageReaderOptions()
        opts.camera_model = camera_model
        pycolmap.Database.open(db_path).close()  # creates the schema; import_images needs an existing file
        pycolmap.import_images(db_path, image_dir, pycolmap.CameraMode.PER_IMAGE, names, opts)
        pairs = list(itertools.combinations(names, 2))
        matches = {(a, b): cache.matches(f"{a}__{b}", lambda a=a, b=b: pair_match_array(
            feats[a], feats[b], match_kwargs, method,
            images=(lambda: read_image(image_dir / a), lambda: read_image(image_dir / b))),
            source=(image_dir / a, image_dir / b))
            for a, b in tqdm(pairs, desc=f"sfm/{method.name} matching", disable=not progress)}
        keypoints = {n: feats[n]["keypoints"] for n in names}
        if any(np.issubdtype(m.dtype, np.floating) for m in matches.values()):  # predicted points: new keypoints
            keypoints, matches = merge_point_matches(keypoints, matches, merge_px)
        with pycolmap.Database.open(db_path) as db:
            ids = {im.name: im.image_id for im in db.read_all_images()}
            missing = [n for n in names if n not in ids]
            if missing:
                raise ValueError(f"pycolmap could not import {missing} from {image_dir}")
            for n in names:
                db.write_keypoints(ids[n], np.ascontiguousarray(keypoints[n] + 0.5, np.float32))
            for (a, b), m in matches.items():
                db.write_matches(ids[a], ids[b], np.ascontiguousarray(m, np.uint32).reshape(-1, 2))
        pairs_path = work_dir / "pairs.txt"
        pairs_path.write_text("".join(f"{a} {b}\n" for a, b in pairs))
        seeds = [seed] if seed is None else [seed + k for k in range(num_seeds)]
        pristine = work_dir / "matches.db"  # the keypoints and matches before any verification wrote into them
        if len(seeds) > 1:
            shutil.copyfile(db_path, pristine)
        runs = []
        for k, s in enumerate(seeds):
            run_dir = work_dir if k == 0 else work_dir / f"seed{s}"
            if k:
                run_dir.mkdir(exist_ok=True)
                shutil.copyfile(pristine, run_dir / "database.db")
            runs.append(_verify_and_map(pycolmap, run_dir / "database.db", image_dir, pairs_path, run_dir / "sparse",
                                        seed=s, num_threads=num_threads, min_num_matches=min_num_matches,
                                        max_runtime_s=max_runtime_s))
        rec, out = runs[0]
        out = {"num_images": len(names), "seed": seeds[0], **out}
        if rec is not None and gt_model is not None:
            out["gt"] = compare_to_gt(rec, gt_model)
        if len(seeds) > 1:
            per_seed = [{"seed": s, **r} for s, (_, r) in zip(seeds, runs)]
            out["seeds"] = per_seed
            out["over_seeds"] = {
                "registered_images_mean": float(np.mean([r["registered_images"] for r in per_seed])),
                "points3D_mean": float(np.mean([r["points3D"] for r in per_seed])),
                "runs_all_registered": int(sum(r["registered_images"] == len(names) for r in per_seed)),
                "num_seeds": len(seeds)}
        return out
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def _verify_and_map(pycolmap, db_path: Path, image_dir: Path, pairs_path: Path, sparse: Path, *, seed: int | None,
                    num_threads: int, min_num_matches: int, max_runtime_s: int | None):
    """Geometric verification and incremental mapping of one database: ``(largest model or None, its stats)``."""
    vopts = pycolmap.TwoViewGeometryOptions()
    mopts = pycolmap.IncrementalPipelineOptions()
    if seed is not None:
        vopts.ransac.random_seed = seed
        mopts.random_seed = seed
    pycolmap.verify_matches(db_path, pairs_path, vopts)
    # a seed alone does not repeat a multi-threaded mapper (measured on sfm/sacre_coeur: 2 threads gave 172
    # and 254 points in two seeded runs, 1 thread 340 both times), so a seeded run maps on one thread
    mopts.num_threads = 1 if seed is not None else num_threads
    mopts.min_num_matches = min_num_matches
    if max_runtime_s is not None:
        mopts.max_runtime_seconds = int(max_runtime_s)
    if sparse.exists():
        shutil.rmtree(sparse)
    sparse.mkdir()
    t0 = time.perf_counter()
    recs = pycolmap.incremental_mapping(db_path, image_dir, sparse, mopts)
    took = time.perf_counter() - t0
    out: dict = {"num_models": len(recs), "mapping_s": round(took, 2),
                 "time_limited": bool(max_runtime_s is not None and took >= max_runtime_s)}
    if not recs:
        return None, {**out, "registered_images": 0, "points3D": 0, "observations": 0, "mean_track_length": 0.0,
                      "mean_reprojection_error": float("nan")}
    rec = max(recs.values(), key=lambda r: r.num_reg_images())
    return rec, {**out, **reconstruction_stats(rec)}


@dataclass
class SfmConfig(BenchmarkConfig):
    name: str = "sfm"
    gt_model: str | None = None  # ground-truth COLMAP model to align to
    min_num_matches: int = 15  # COLMAP's mapper option
    seed: int | None = 0  # COLMAP's random seed (verification RANSAC and mapper): repeatable numbers; null: random
    # the same matches verified and mapped at seeds seed .. seed+num_seeds-1: the mean registered images over them
    # (one seed of a ten-photo scene does not rank methods; docs/results/real.md#the-sfm-smoke-test-over-ten-seeds)
    num_seeds: int = 1
    max_runtime_s: int | None = None  # COLMAP's cap on each mapping, in whole seconds (it keeps the model it has)
    # matcher=caps_soft: a predicted point within merge_px of a keypoint becomes it, the others merge on a merge_px grid
    merge_px: float = 2.0


@register_benchmark
class Sfm(MethodBenchmark):
    """pycolmap reconstruction with each method's features (one result per method)."""

    name = "sfm"
    Config = SfmConfig

    def load(self, cfg) -> Path:
        root = Path(cfg.root)
        return root / "images" if (root / "images").is_dir() else root

    def evaluate(self, cfg, method, ctx, cache, data):
        return run_sfm(data, method, work_dir=Path(ctx.output_dir) / f"sfm_{method.name}",
                       match_kwargs=ctx.match_kwargs, cache=cache, gt_model=cfg.gt_model,
                       min_num_matches=cfg.min_num_matches, progress=ctx.progress, seed=cfg.seed,
                       merge_px=cfg.merge_px, num_seeds=cfg.num_seeds, max_runtime_s=cfg.max_runtime_s)

    def table(self, results):
        head = ["method", "#registered", "#points3D", "#observations", "track length", "reproj. err (px)",
                "rot err (deg)", "centre err"]
        seeded = [r["seeds"] for r in results.values() if r.get("seeds")]
        if seeded:  # every method mapped at the same seeds
            head.insert(2, f"#registered, seeds {seeded[0][0]['seed']}-{seeded[0][-1]['seed']}: mean (each)")
        rows = []
        for name, r in results.items():
            gt = r.get("gt") or {}
            row = [name, f"{r['registered_images']}/{r['num_images']}", str(r["points3D"]),
                   str(r["observations"]), f"{r['mean_track_length']:.2f}", f"{r['mean_reprojection_error']:.2f}",
                   f"{gt['rotation_error_deg_median']:.2f}" if gt.get("aligned") else "-",
                   f"{gt['center_error_median']:.3f}" if gt.get("aligned") else "-"]
            if seeded:
                row.insert(2, f"{r['over_seeds']['registered_images_mean']:.1f} "
                              f"({', '.join(str(x['registered_images']) for x in r['seeds'])})" if r.get("seeds")
                           else "-")
            rows.append(row)
        limited = [f"{name} (seed {x['seed']})" for name, r in results.items()
                   for x in (r.get("seeds") or [r]) if x.get("time_limited")]
        note = (f"\nCut short by benchmark.max_runtime_s (COLMAP kept the model it had): {', '.join(limited)}.\n"
                if limited else "")
        return markdown_table(head, rows) + note
