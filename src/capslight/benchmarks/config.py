"""Typed configs of ``capslight-eval`` (Hydra ConfigStore name ``eval_schema``).

``conf/eval.yaml`` starts its defaults list with ``eval_schema``; each ``conf/benchmark/<name>.yaml`` starts from
``<name>_schema``, the config dataclass of that benchmark (stored by :func:`register_configs` from the benchmark
registry), and the ``method/*`` YAML files are merged into :class:`MethodConfig`: a misspelt key or a wrong type
fails at compose time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, OmegaConf

from capslight.descriptor_layout import check_coarse_weight, check_descriptor_scales, descriptor_levels

__all__ = ["MethodConfig", "CacheConfig", "WandbConfig", "EvalConfig", "register_configs", "validate"]


@dataclass
class MethodConfig:
    name: str = "sift"  # a registered method: caps | sift | rootsift | orb | ...
    detector: str = "sift"  # keypoints (sift | orb | harris | gftt | hessian | dog | grid | superpoint)
    superpoint_weights: str | None = None  # local SuperPoint state-dict file for detector=superpoint
    # caps: the levels of the descriptor, [coarse, fine] (the paper's concatenation), [coarse] or [fine]
    levels: list[str] = field(default_factory=lambda: ["coarse", "fine"])
    # caps: the coarse level's weight in the coarse || fine descriptor (null: the checkpoint's
    # model.descriptor_coarse_weight; 1 is the paper's concatenation)
    coarse_weight: float | None = None
    # caps: the input scales of the descriptor pyramid, e.g. [1, 1.5, 2] (null: the checkpoint's
    # model.descriptor_scales; [1] is the paper's one pass)
    scales: list[float] | None = None
    # caps: the test-time frame search (capslight.features.frames, not the paper's): each image is also described
    # rotated by each angle and scaled by each factor, and a pair is matched at the frames with the most
    # distinctive matches; null / null: off
    frame_rotations_deg: list[float] | None = None
    frame_scales: list[float] | None = None
    # caps: keypoint-frame steering (capslight.features.steering, not the paper's): each keypoint described in the
    # image turned by its detected orientation (this many bins) and resized toward steer_canonical_size px by one of
    # steer_scales; null / null: off
    steer_rotation_bins: int | None = None
    steer_scales: list[float] | None = None
    steer_canonical_size: float = 8.0
    # caps: the upright descriptor (turn 0) beside the steered one, 2 D per keypoint; needs steer_rotation_bins > 1
    steer_keep_upright: bool = False
    max_keypoints: int = 2048
    ratio: float | None = None  # ratio test (null: mutual NN only, the paper's protocols)
    max_distance: float | None = None
    device: str = "cpu"


@dataclass
class CacheConfig:
    enabled: bool = True
    dir: str = "outputs/eval_cache"


@dataclass
class WandbConfig:
    enabled: bool = False
    project: str = "capslight"
    mode: str = "offline"


@dataclass
class EvalConfig:
    benchmark: Any = MISSING  # the dataclass of the chosen benchmark (benchmark=<name>)
    method: MethodConfig = field(default_factory=MethodConfig)
    matcher: Any = MISSING  # the dataclass of the chosen matcher (matcher=mnn|ratio|lightglue|caps_soft)
    # Evaluate several methods in one run (one table, one row each) with the same settings; null: method.name.
    methods: list[str] | None = None
    ckpt: str | None = None  # capslight checkpoint for method caps; None: the shipped weights
    output_dir: str = "${hydra:runtime.output_dir}"
    cache: CacheConfig = field(default_factory=CacheConfig)
    wandb: WandbConfig = field(default_factory=WandbConfig)
    plots: bool = True
    progress: bool = True


def register_configs() -> None:
    from capslight.benchmarks.base import benchmark_class, benchmark_names

    cs = ConfigStore.instance()
    cs.store(name="eval_schema", node=EvalConfig)
    from capslight.features.matcher_registry import register_matcher_configs

    register_matcher_configs()
    for name in benchmark_names():
        cs.store(group="benchmark", name=f"{name}_schema", node=benchmark_class(name).Config)


def validate(cfg) -> None:
    """Checks a type cannot express; ``ValueError`` naming the key."""
    from capslight.benchmarks.base import benchmark_names
    from capslight.benchmarks.estimators import RANSAC_BACKENDS
    from capslight.features.methods import method_names

    errors = []
    b, m = cfg.benchmark, cfg.method
    if b.name not in benchmark_names():
        errors.append(f"benchmark.name={b.name!r} is not one of {benchmark_names()}")
    if not b.root:
        errors.append("benchmark.root must be set (benchmark.root=PATH)")
    for name in list(cfg.methods or [m.name]):
        if name not in method_names():
            errors.append(f"method {name!r} is not one of {method_names()}")
    try:
        descriptor_levels(list(m.get("levels") or []))
    except ValueError as e:
        errors.append(f"method.{e}")
    if m.get("coarse_weight") is not None:
        try:
            check_coarse_weight("method.coarse_weight", m.coarse_weight)
        except ValueError as e:
            errors.append(str(e))
    if m.get("scales") is not None:
        try:
            check_descriptor_scales("method.scales", list(m.scales))
        except (TypeError, ValueError) as e:
            errors.append(str(e))
    if m.get("frame_rotations_deg") is not None or m.get("frame_scales") is not None:
        from capslight.features.frames import frame_grid

        try:
            frame_grid(m.frame_rotations_deg, m.frame_scales)
        except ValueError as e:
            errors.append(str(e))
        if b.name == "pck":  # dense descriptors at grid points: no pair of keypoint sets to search frames for
            errors.append("method.frame_rotations_deg / method.frame_scales do not apply to benchmark=pck (dense "
                          "matching); use hpatches, homography, pose, sfm or shards")
        matcher = None if OmegaConf.is_missing(cfg, "matcher") else cfg.matcher.name
        if matcher not in (None, "mnn", "ratio"):
            errors.append(f"method.frame_rotations_deg / method.frame_scales need matcher=mnn or ratio (the search "
                          f"matches each frame by nearest neighbours), not matcher={matcher}")
    if m.get("steer_rotation_bins") is not None or m.get("steer_scales") is not None:
        from capslight.features.steering import STEERABLE_DETECTORS, steering_frames

        try:
            steering_frames(1 if m.steer_rotation_bins is None else m.steer_rotation_bins, m.steer_scales,
                            m.steer_canonical_size)
        except ValueError as e:
            errors.append(str(e))
        if m.detector not in STEERABLE_DETECTORS:
            errors.append(f"method.steer_rotation_bins / method.steer_scales need a detector with orientations and "
                          f"sizes, method.detector one of {STEERABLE_DETECTORS}; got {m.detector!r}")
        if b.name in ("pck", "shards"):  # these describe given points, which have no orientation
            errors.append(f"method.steer_rotation_bins / method.steer_scales do not apply to benchmark={b.name} "
                          f"(it describes given points, without orientations); use hpatches, homography, pose or sfm")
        if m.get("frame_rotations_deg") is not None or m.get("frame_scales") is not None:
            errors.append("method.steer_* and method.frame_* (the frame search) do not combine; turn one off")
    if m.get("steer_keep_upright") and (m.get("steer_rotation_bins") is None or m.steer_rotation_bins < 2):
        errors.append(f"method.steer_keep_upright=true needs steering with turns, method.steer_rotation_bins > 1; "
                      f"got {m.get('steer_rotation_bins')!r}")
    if m.detector == "superpoint" and not m.superpoint_weights:
        errors.append("method.detector=superpoint needs method.superpoint_weights=<path to a SuperPoint state dict>")
    if "ransac" in b and b.ransac not in RANSAC_BACKENDS:
        errors.append(f"benchmark.ransac={b.ransac!r} is not one of {RANSAC_BACKENDS}")
    if "ransac_threshold_px" in b and b.ransac_threshold_px <= 0:
        errors.append(f"benchmark.ransac_threshold_px={b.ransac_threshold_px} must be > 0")
    # counts that would silently give an empty or meaningless evaluation (null: all / the method's default)
    for key in ("max_sequences", "max_pairs", "max_keypoints", "num_keypoints", "query_step", "dense_stride"):
        if b.get(key) is not None and b[key] <= 0:
            errors.append(f"benchmark.{key}={b[key]} must be > 0" + (" (or null)" if key.startswith("max") else ""))
    if m.max_keypoints is not None and m.max_keypoints <= 0:
        errors.append(f"method.max_keypoints={m.max_keypoints} must be > 0")
    if b.get("resize") is not None and b.resize <= 0:
        errors.append(f"benchmark.resize={b.resize} must be > 0 (or null: native size)")
    if OmegaConf.is_missing(cfg, "matcher"):  # a config built in code rather than composed from eval.yaml
        errors.append("matcher must be set (matcher=mnn|ratio|lightglue|caps_soft; eval.yaml's default is mnn)")
    elif cfg.matcher.name != "mnn" and (m.ratio is not None or m.max_distance is not None):
        errors.append(f"method.ratio / method.max_distance apply to matcher=mnn, not matcher={cfg.matcher.name} "
                      f"(matcher=ratio matcher.ratio=R is the ratio test)")
    if not OmegaConf.is_missing(cfg, "matcher") and cfg.matcher.name == "caps_soft":
        from capslight.features.soft_matching import check_soft_options

        others = [n for n in list(cfg.methods or [m.name]) if n != "caps"]
        if others:
            errors.append(f"matcher=caps_soft matches with the CAPS network: methods must all be caps, not {others}")
        if b.name not in ("pose", "hpatches", "homography", "sfm"):
            errors.append(f"matcher=caps_soft applies to benchmark=pose, hpatches, homography or sfm, not "
                          f"benchmark={b.name} (it matches image pairs through their keypoints)")
        try:
            check_soft_options(cfg.matcher.sigma_max, cfg.matcher.top_k, cfg.matcher.cycle_px)
        except ValueError as e:
            errors.append(str(e))
    if m.ratio is not None and not 0 < m.ratio <= 1:
        errors.append(f"method.ratio={m.ratio} must be in (0, 1]")
    if errors:
        raise ValueError("invalid eval config:\n  " + "\n  ".join(errors))
