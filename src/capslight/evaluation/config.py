"""Typed configs of ``capslight-eval`` (Hydra ConfigStore name ``eval_schema``).

``conf/eval.yaml`` starts its defaults list with ``eval_schema``, so the ``benchmark/*`` and ``method/*`` YAML
files are merged into these dataclasses: a misspelt key or a wrong type fails at compose time.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hydra.core.config_store import ConfigStore

BENCHMARKS = ("hpatches", "pck", "homography", "pose", "sfm", "shards")
METHODS = ("caps", "sift", "rootsift", "orb")

__all__ = ["BenchmarkConfig", "MethodConfig", "CacheConfig", "WandbConfig", "EvalConfig", "register_configs",
           "validate", "BENCHMARKS", "METHODS"]


@dataclass
class BenchmarkConfig:
    name: str = "hpatches"  # hpatches | pck | homography | pose | sfm | shards
    root: str | None = None  # data folder (or shard file / glob for shards)
    thresholds: list[float] = field(default_factory=lambda: [float(t) for t in range(1, 11)])  # MMA / PCK px
    epsilons: list[float] = field(default_factory=lambda: [1.0, 3.0, 5.0])  # homography corner error px
    max_keypoints: int | None = None  # overrides method.max_keypoints (homography: 1000, SuperPoint's protocol)
    ransac: str = "opencv"  # opencv | poselib (homography, pose)
    ransac_threshold_px: float = 3.0  # homography: reprojection px; pose: epipolar px (pose.yaml sets 1.0)
    max_pairs: int | None = None
    max_sequences: int | None = None
    query_step: int = 16  # pck: grid step of the query points in image 1
    dense_stride: int = 4  # pck: stride of the dense descriptors of image k
    gt_model: str | None = None  # sfm: ground-truth COLMAP model to align to
    min_num_matches: int = 15  # sfm: COLMAP's mapper option
    num_keypoints: int = 1024  # shards: SIFT keypoints per image


@dataclass
class MethodConfig:
    name: str = "sift"  # caps | sift | rootsift | orb
    detector: str = "sift"  # keypoints for caps (sift | orb | harris | gftt | hessian | dog | grid | superpoint)
    superpoint_weights: str | None = None  # local SuperPoint state-dict file for detector=superpoint
    # caps: the levels of the descriptor, [coarse, fine] (the paper's concatenation), [coarse] or [fine]
    levels: list[str] = field(default_factory=lambda: ["coarse", "fine"])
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
    benchmark: BenchmarkConfig = field(default_factory=BenchmarkConfig)
    method: MethodConfig = field(default_factory=MethodConfig)
    # Evaluate several methods in one run (one table, one row each) with the same settings; null: method.name.
    methods: list[str] | None = None
    ckpt: str | None = None  # capslight checkpoint for method caps
    output_dir: str = "${hydra:runtime.output_dir}"
    cache: CacheConfig = field(default_factory=CacheConfig)
    wandb: WandbConfig = field(default_factory=WandbConfig)
    plots: bool = True
    progress: bool = True


def register_configs() -> None:
    ConfigStore.instance().store(name="eval_schema", node=EvalConfig)


def validate(cfg) -> None:
    """Checks a type cannot express; ``ValueError`` naming the key."""
    errors = []
    b, m = cfg.benchmark, cfg.method
    if b.name not in BENCHMARKS:
        errors.append(f"benchmark.name={b.name!r} is not one of {BENCHMARKS}")
    if not b.root:
        errors.append("benchmark.root must be set (benchmark.root=PATH)")
    for name in list(cfg.methods or [m.name]):
        if name not in METHODS:
            errors.append(f"method {name!r} is not one of {METHODS}")
        if name == "caps" and not cfg.ckpt:
            errors.append("method caps needs ckpt=<path to a capslight checkpoint>")
    from capslight.models.caps_net import descriptor_levels

    try:
        descriptor_levels(list(m.get("levels") or []))
    except ValueError as e:
        errors.append(f"method.{e}")
    if m.detector == "superpoint" and not m.superpoint_weights:
        errors.append("method.detector=superpoint needs method.superpoint_weights=<path to a SuperPoint state dict>")
    if b.ransac not in ("opencv", "poselib"):
        errors.append(f"benchmark.ransac={b.ransac!r} is not opencv|poselib")
    if b.ransac_threshold_px <= 0:
        errors.append(f"benchmark.ransac_threshold_px={b.ransac_threshold_px} must be > 0")
    if m.ratio is not None and not 0 < m.ratio <= 1:
        errors.append(f"method.ratio={m.ratio} must be in (0, 1]")
    if errors:
        raise ValueError("invalid eval config:\n  " + "\n  ".join(errors))
