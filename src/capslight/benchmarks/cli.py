"""``capslight-eval benchmark=NAME benchmark.root=PATH method=caps|sift|rootsift|orb [ckpt=...]``.

A plain :func:`run_eval` behind a thin ``@hydra.main``: it builds the methods from the method registry, runs the
benchmark from the benchmark registry, and writes ``results.json``, ``results.md`` (the benchmark's table) and its
plots to the output folder, logging to W&B when ``wandb.enabled=true``. Predictions are cached in HDF5 under
``cache.dir`` (:class:`~capslight.benchmarks.base.RunContext`).
"""

from __future__ import annotations

import json
import math
from dataclasses import fields
from pathlib import Path

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf

from capslight.benchmarks.base import RunContext, benchmark_class
from capslight.benchmarks.config import register_configs, validate
from capslight.config import conf_search_path
from capslight.features.methods import build_method, method_class

__all__ = ["run_eval", "build_methods", "main", "CONF_DIR"]

# $CAPSLIGHT_CONF, the checkout's conf/ (editable install) or the wheel's pkg://capslight._conf
CONF_DIR = conf_search_path()
register_configs()


def build_methods(cfg) -> dict:
    """``{name: method}`` for ``cfg.methods`` (or ``cfg.method.name``) with the shared ``cfg.method`` settings.

    A method other than ``caps`` and the one ``method.name`` names keeps its own detector (ORB at ORB keypoints)."""
    m = cfg.method
    shared = {"max_keypoints": cfg.benchmark.max_keypoints or m.max_keypoints, "ckpt": cfg.ckpt, "device": m.device,
              "superpoint_weights": m.superpoint_weights, "levels": list(m.levels) if m.levels else None,
              "resize": cfg.benchmark.resize, "detector": m.detector, "coarse_weight": m.coarse_weight,
              "frame_rotations_deg": _list_or_none(m.get("frame_rotations_deg")),
              "frame_scales": _list_or_none(m.get("frame_scales")), "scales": _list_or_none(m.get("scales")),
              "steer_rotation_bins": m.get("steer_rotation_bins"), "steer_scales": _list_or_none(m.get("steer_scales")),
              "steer_canonical_size": float(m.get("steer_canonical_size", 8.0)),
              "steer_keep_upright": bool(m.get("steer_keep_upright", False))}
    out = {}
    for name in list(cfg.methods or [m.name]):
        known = {f.name for f in fields(method_class(name).Config)}
        opts = {k: v for k, v in shared.items() if k in known}
        if name not in ("caps", m.name):
            opts.pop("detector", None)
        out[name] = build_method(name, **opts)
    return out


def _list_or_none(x):
    return None if x is None else [float(v) for v in x]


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


def _match_kwargs(cfg) -> dict:
    """What the benchmarks match with (:func:`~capslight.features.matcher_registry.match_features`): for ``matcher=mnn``
    mutual NN with ``method.ratio`` / ``method.max_distance`` (the keys the prediction caches have always had),
    otherwise the matcher's config by name."""
    if cfg.matcher.name == "mnn":
        return {"ratio": cfg.method.ratio, "max_distance": cfg.method.max_distance}
    return OmegaConf.to_container(cfg.matcher, resolve=True)


def run_eval(cfg: DictConfig) -> dict:
    """Run ``cfg.benchmark`` for every method; write results.json / results.md / plots; return the results."""
    validate(cfg)
    out_dir = Path(cfg.output_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    bench = benchmark_class(cfg.benchmark.name)()
    bcfg = OmegaConf.to_object(cfg.benchmark)
    ctx = RunContext(match_kwargs=_match_kwargs(cfg),
                     cache_dir=cfg.cache.dir if cfg.cache.enabled else None, output_dir=out_dir, progress=cfg.progress)
    methods = build_methods(cfg)
    results = bench.run(bcfg, methods, ctx)
    table = bench.table(results)
    ransac = f"; ransac={bcfg.ransac} @ {bcfg.ransac_threshold_px} px" if hasattr(bcfg, "ransac") else ""
    mk = ", ".join(f"{k}={v}" for k, v in ctx.match_kwargs.items() if k != "name")
    frames = [f"{n}: test-time frame search over {len(m.frames)} frames (rotation deg, scale) {m.frames.tolist()}, "
              f"not the paper's protocol" for n, m in methods.items() if getattr(m, "frames", None) is not None]
    header = (f"# {bcfg.name} on {bcfg.root}\n\nmatcher: {cfg.matcher.name}, {mk}{ransac}\n\n"
              + "".join(f"{line}\n\n" for line in frames))
    (out_dir / "results.md").write_text(header + table)
    payload = {"config": OmegaConf.to_container(cfg, resolve=True), "results": results}
    (out_dir / "results.json").write_text(json.dumps(_jsonable(payload), indent=1))
    plots = bench.plots(bcfg, results, methods, ctx) if cfg.plots else []
    if cfg.wandb.enabled:
        import wandb

        run = wandb.init(project=cfg.wandb.project, mode=cfg.wandb.mode, dir=str(out_dir),
                         config=payload["config"], job_type=f"eval-{bcfg.name}")
        run.log({"results_table": wandb.Table(columns=["markdown"], data=[[table]])}
                | {p.stem: wandb.Image(str(p)) for p in plots if p is not None})
        run.finish()
    print(header + table)
    print(f"results: {out_dir / 'results.json'}")
    return results


@hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="eval")
def _hydra_main(cfg: DictConfig) -> None:
    run_eval(cfg)


def main() -> None:
    _hydra_main()


if __name__ == "__main__":
    main()
