"""``capslight-eval benchmark=NAME benchmark.root=PATH method=caps|sift|rootsift|orb [ckpt=...]``.

A plain :func:`run_eval` behind a thin ``@hydra.main``. Every method runs through the same code path; each run
writes ``results.json``, ``results.md`` (one row per method) and PNG plots to its output folder, and logs to W&B
when ``wandb.enabled=true``. Predictions are cached in HDF5 under ``cache.dir`` keyed by the method config hash
(including the checkpoint's path/size/mtime) and the matcher/benchmark settings.
"""

from __future__ import annotations

import glob
import json
import math
import os
from pathlib import Path
from typing import Any

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf

from capslight.evaluation.config import register_configs, validate

__all__ = ["run_eval", "format_table", "main"]

CONF_DIR = Path(os.environ.get("CAPSLIGHT_CONF", Path(__file__).resolve().parents[3] / "conf"))
register_configs()


def _match_kwargs(cfg) -> dict[str, Any]:
    return {"ratio": cfg.method.ratio, "max_distance": cfg.method.max_distance}


def _build(cfg, name: str):
    from capslight.evaluation.methods import build_method

    mk = cfg.benchmark.max_keypoints or cfg.method.max_keypoints
    det = cfg.method.detector if name == "caps" or cfg.method.name == name else name.replace("rootsift", "sift")
    return build_method(name, max_keypoints=mk, detector=det, ckpt=cfg.ckpt, device=cfg.method.device,
                        superpoint_weights=cfg.method.get("superpoint_weights"),
                        levels=cfg.method.get("levels"))


def _cache(cfg, method, bench_key: dict):
    from capslight.evaluation.cache import NullCache, PredictionCache
    from capslight.evaluation.methods import fingerprint

    if not cfg.cache.enabled:
        return NullCache()
    fp = fingerprint({"method": method.config(), "bench": bench_key})
    root = Path(cfg.benchmark.root).resolve()
    return PredictionCache(Path(cfg.cache.dir) / cfg.benchmark.name / f"{method.name}-{fp}.h5",
                           fingerprint=f"{fp}:{root}")


def _run_one(cfg, method) -> dict:
    b = cfg.benchmark
    mkw = _match_kwargs(cfg)
    key = {"match": mkw, "root": str(Path(b.root).resolve())}
    if b.name in ("hpatches", "homography", "pose", "sfm"):
        cache = _cache(cfg, method, key)
    else:
        cache = None
    try:
        if b.name == "hpatches":
            from capslight.evaluation.hpatches import evaluate_hpatches

            return evaluate_hpatches(b.root, method, thresholds=b.thresholds, match_kwargs=mkw, cache=cache,
                                     progress=cfg.progress, max_sequences=b.max_sequences)
        if b.name == "homography":
            from capslight.evaluation.homography import evaluate_homography

            return evaluate_homography(b.root, method, epsilons=b.epsilons, backend=b.ransac,
                                       threshold_px=b.ransac_threshold_px, match_kwargs=mkw, cache=cache,
                                       progress=cfg.progress, max_sequences=b.max_sequences)
        if b.name == "pck":
            from capslight.evaluation.pck import evaluate_pck

            return evaluate_pck(b.root, method, thresholds=b.thresholds, query_step=b.query_step,
                                dense_stride=b.dense_stride, progress=cfg.progress, max_sequences=b.max_sequences)
        if b.name == "pose":
            from capslight.evaluation.pose import evaluate_pose, pose_samples

            return evaluate_pose(pose_samples(b.root, b.max_pairs), method, backend=b.ransac,
                                 threshold_px=b.ransac_threshold_px, match_kwargs=mkw, cache=cache,
                                 progress=cfg.progress)
        if b.name == "sfm":
            from capslight.evaluation.sfm import run_sfm

            root = Path(b.root)
            image_dir = root / "images" if (root / "images").is_dir() else root
            return run_sfm(image_dir, method, work_dir=Path(cfg.output_dir) / f"sfm_{method.name}",
                           match_kwargs=mkw, cache=cache, gt_model=b.gt_model, min_num_matches=b.min_num_matches,
                           progress=cfg.progress)
        raise ValueError(f"benchmark.name={b.name!r} is not handled here")
    finally:
        if cache is not None:
            cache.close()


def _shard_paths(root: str) -> list[str]:
    p = Path(root)
    paths = sorted(glob.glob(str(p / "*.h5"))) if p.is_dir() else sorted(glob.glob(root))
    if not paths:
        raise ValueError(f"benchmark.root={root!r} matches no .h5 shards")
    return paths


def _pct(v: float) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * v:.1f}"


def format_table(benchmark: str, results: dict[str, dict]) -> str:
    """Markdown table, one row per method, for any benchmark's results."""
    rows: list[list[str]] = []
    if benchmark == "hpatches":
        r0 = next(iter(results.values()))
        ths = r0["thresholds"]
        head = ["method", "split"] + [f"MMA@{t:g}" for t in ths] + ["#features", "#matches"]
        for name, r in results.items():
            for split, v in r["mma"].items():
                rows.append([name, split] + [_pct(x) for x in v] + [f"{r['num_features']:.0f}",
                                                                    f"{r['num_matches'][split]:.0f}"])
    elif benchmark == "pck":
        ths = next(iter(results.values()))["thresholds"]
        head = ["method", "split"] + [f"PCK@{t:g}" for t in ths]
        for name, r in results.items():
            for split, v in r["pck"].items():
                rows.append([name, split] + [_pct(x) for x in v])
    elif benchmark == "homography":
        eps = next(iter(results.values()))["epsilons"]
        head = ["method", "split"] + [f"acc@{e:g}px" for e in eps] + ["mean corner err"]
        for name, r in results.items():
            for split, v in r["accuracy"].items():
                rows.append([name, split] + [_pct(x) for x in v] + [f"{r['mean_corner_error'][split]:.2f}"])
    elif benchmark == "pose":
        head = ["method", "subset", "#pairs", "R@5", "t@5", "R@10", "t@10", "AUC@5", "AUC@10", "AUC@20", "#matches"]
        for name, r in results.items():
            for g, v in r["groups"].items():
                rows.append([name, g, str(v["num_pairs"]), _pct(v["acc_R"][0]), _pct(v["acc_t"][0]),
                             _pct(v["acc_R"][1]), _pct(v["acc_t"][1])] + [_pct(a) for a in v["auc"]]
                            + [f"{v['mean_matches']:.0f}"])
    elif benchmark == "sfm":
        head = ["method", "#registered", "#points3D", "#observations", "track length", "reproj. err (px)",
                "rot err (deg)", "centre err"]
        for name, r in results.items():
            gt = r.get("gt") or {}
            rows.append([name, f"{r['registered_images']}/{r['num_images']}", str(r["points3D"]),
                         str(r["observations"]), f"{r['mean_track_length']:.2f}",
                         f"{r['mean_reprojection_error']:.2f}",
                         f"{gt['rotation_error_deg_median']:.2f}" if gt.get("aligned") else "-",
                         f"{gt['center_error_median']:.3f}" if gt.get("aligned") else "-"])
    else:
        raise ValueError(f"no table format for benchmark {benchmark!r}")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def _plots(benchmark: str, results: dict[str, dict], out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    key = {"hpatches": ("mma", "thresholds", "MMA"), "pck": ("pck", "thresholds", "PCK")}.get(benchmark)
    if key is None:
        return paths
    field_, thr, label = key
    splits = list(next(iter(results.values()))[field_])
    fig, axes = plt.subplots(1, len(splits), figsize=(4 * len(splits), 3.5), squeeze=False)
    for ax, split in zip(axes[0], splits):
        for name, r in results.items():
            if split in r[field_]:
                ax.plot(r[thr], r[field_][split], marker="o", ms=3, label=name)
        ax.set_title(f"{label} ({split})")
        ax.set_xlabel("threshold [px]")
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
    axes[0][0].legend()
    fig.tight_layout()
    p = out_dir / f"{benchmark}_{label.lower()}.png"
    fig.savefig(p, dpi=100)
    plt.close(fig)
    paths.append(p)
    return paths


def _match_figure(cfg, method, out_dir: Path) -> Path | None:
    """Matches of the first pair of an HPatches-layout root (green: correct at 3 px, red: wrong)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from capslight.evaluation.hpatches import list_sequences, load_sequence, warp_points
    from capslight.evaluation.keypoints import read_image
    from capslight.evaluation.matching import mutual_nn_match

    seq = load_sequence(list_sequences(cfg.benchmark.root)[0])
    im0, im1 = read_image(seq.image_paths[0]), read_image(seq.image_paths[1])
    f0, f1 = method.extract(im0), method.extract(im1)
    m = mutual_nn_match(f0["descriptors"], f1["descriptors"], **_match_kwargs(cfg)).indices
    p0, p1 = f0["keypoints"][m[:, 0]], f1["keypoints"][m[:, 1]]
    ok = np.linalg.norm(warp_points(p0, seq.homographies[2]) - p1, axis=1) <= 3
    h = max(im0.shape[0], im1.shape[0])
    canvas = np.zeros((h, im0.shape[1] + im1.shape[1], 3), np.uint8)
    canvas[: im0.shape[0], : im0.shape[1]] = im0
    canvas[: im1.shape[0], im0.shape[1]:] = im1
    fig, ax = plt.subplots(figsize=(12, 12 * h / canvas.shape[1]))
    ax.imshow(canvas)
    sel = np.random.default_rng(0).permutation(len(m))[:300]
    for i in sel:
        ax.plot([p0[i, 0], p1[i, 0] + im0.shape[1]], [p0[i, 1], p1[i, 1]], lw=0.5, color="lime" if ok[i] else "red")
    ax.set_title(f"{method.name}: {seq.name} 1-2, {int(ok.sum())}/{len(m)} correct at 3 px")
    ax.axis("off")
    p = out_dir / f"matches_{method.name}_{seq.name}.png"
    fig.savefig(p, dpi=80, bbox_inches="tight")
    plt.close(fig)
    return p


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)  # JSON has no inf/nan
    return x


def run_eval(cfg: DictConfig) -> dict:
    """Run ``cfg.benchmark`` for every method; write results.json / results.md / plots; return the results."""
    validate(cfg)
    out_dir = Path(cfg.output_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = list(cfg.methods or [cfg.method.name])
    results: dict[str, dict] = {}
    if cfg.benchmark.name == "shards":
        from capslight.evaluation.shards_eval import evaluate_shards, format_markdown

        describers = {n: _build(cfg, n).describe for n in names}
        res = evaluate_shards(_shard_paths(cfg.benchmark.root), describers, cfg.benchmark.max_pairs,
                              cfg.benchmark.num_keypoints, cfg.benchmark.thresholds, progress=cfg.progress)
        table = format_markdown(res)
        results = res
    else:
        for n in names:
            results[n] = _run_one(cfg, _build(cfg, n))
        table = format_table(cfg.benchmark.name, results)
    header = (f"# {cfg.benchmark.name} on {cfg.benchmark.root}\n\n"
              f"matcher: mutual NN, ratio={cfg.method.ratio}, max_distance={cfg.method.max_distance}; "
              f"ransac={cfg.benchmark.ransac} @ {cfg.benchmark.ransac_threshold_px} px\n\n")
    (out_dir / "results.md").write_text(header + table)
    payload = {"config": OmegaConf.to_container(cfg, resolve=True), "results": results}
    (out_dir / "results.json").write_text(json.dumps(_jsonable(payload), indent=1))
    plots = []
    if cfg.plots and cfg.benchmark.name != "shards":
        plots = _plots(cfg.benchmark.name, results, out_dir)
        if cfg.benchmark.name in ("hpatches", "homography", "pck"):
            plots += [_match_figure(cfg, _build(cfg, n), out_dir) for n in names]
    if cfg.wandb.enabled:
        import wandb

        run = wandb.init(project=cfg.wandb.project, mode=cfg.wandb.mode, dir=str(out_dir),
                         config=payload["config"], job_type=f"eval-{cfg.benchmark.name}")
        run.log({"results_table": wandb.Table(columns=["markdown"], data=[[table]])}
                | {p.stem: wandb.Image(str(p)) for p in plots if p is not None})
        run.finish()
    print(header + table)
    print(f"results: {out_dir / 'results.json'}")
    return results


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="eval")
def _hydra_main(cfg: DictConfig) -> None:
    run_eval(cfg)


def main() -> None:
    _hydra_main()


if __name__ == "__main__":
    main()
