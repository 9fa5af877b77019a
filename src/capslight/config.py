"""Typed structured configs for training (Hydra ConfigStore).

``conf/train.yaml`` starts its defaults list with ``train_schema`` (the :class:`TrainConfig` below), so every YAML
file of every group is merged *into* these dataclasses: an unknown key (a misspelt override or a typo in a YAML file)
or a value of the wrong type fails at compose time with a message naming the key and the dataclass.
Semantic checks that a type cannot express (a negative lr, an unknown backbone) are in :func:`validate`, which runs
before any data is read.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig

from capslight.descriptor_layout import check_coarse_weight

BACKBONES = ("resnet18", "resnet34", "resnet50")


@dataclass
class BackboneConfig:
    name: str = "resnet18"  # resnet18 | resnet34 | resnet50 (torchvision), truncated after layer3
    # null: random init (default, and every test); "imagenet" (torchvision's DEFAULT: IMAGENET1K_V2 for ResNet-50),
    # "imagenet_v1" (the authors': torchvision <= 0.12's pretrained=True), "imagenet_v2": torchvision's weights API
    # (needs the weights cached or a network); any other string: a local state-dict file of a torchvision ResNet.
    weights: str | None = None
    coarse_dim: int = 128
    fine_dim: int = 128


@dataclass
class MatchingConfig:
    similarity: str = "correlation"  # correlation (the paper) | neg_distance
    # Scores are divided by this. Descriptors are unit vectors, so correlations lie in [-1, 1]: with T = 1 the
    # distribution can never be sharper than e^2 between cells and a network does not learn; 0.1 allows e^20.
    temperature: float = 0.1
    window_frac: float = 0.125  # fine window side as a fraction of the fine map's side (the paper: 1/8)
    window_center: str = "argmax"  # argmax (the paper) | expectation of the coarse distribution
    # Fine-window scores: dense (whole-map correlation, then gather: fastest, memory O(B N h w)) | lowmem (window
    # cells only: memory O(B N n^2), slower per query) | auto: dense while B * N * h * w <= window_dense_max_elems.
    # 5M (measured, docs/results/performance.md): dense for a 500-query batch of 2 at 320x240 (4.8M: 49 vs 40 MiB, a
    # little faster), lowmem beyond (2000 queries: 214 MiB dense vs 69 MiB lowmem, same time).
    window_impl: str = "auto"
    window_dense_max_elems: int = 5_000_000
    # Switches toward the authors' implementation (docs/reference-differences.md); the defaults are capslight's
    # except where the fidelity sweep measured the authors' value better (DEFAULT_IS_REFERENCE).
    normalize: bool = True  # L2-normalise descriptors before matching (reference: false, with temperature 1)
    std_mode: str = "total_px"  # total_px: sqrt(var_x + var_y) px | reference: sqrt(var_x) + sqrt(var_y), normalised
    # reference (the default, DEFAULT_IS_REFERENCE): the coarse cycle from the coarse peak, the fine cycle window
    # on the query | capslight: from the coarse expectation, window at the coarse backward argmax
    cycle: str = "reference"
    window: str = "grid"  # grid: n x n cells (n even) | reference: int(f h) x int(f w) bilinear samples, zero padding
    # std_mode=reference's per-axis variance: two_pass (sum p (u - E u)^2) | one_pass (the authors' E[u^2] - E[u]^2,
    # which rounds to noise or the 1e-10 clamp in float32 for a sharp match; docs/reference-differences.md)
    variance: str = "two_pass"


@dataclass
class ModelConfig:
    backbone: BackboneConfig = field(default_factory=BackboneConfig)
    matching: MatchingConfig = field(default_factory=MatchingConfig)
    coarse_to_fine: bool = True  # false: single-scale (ablation no_c2f): the fine map searched over the whole image
    channels_last: bool = True  # memory format of the backbone (about 3x faster with bf16 on CPU)
    decoder: str = "light"  # light | reference (conv+bias+BN+ELU, up-sample then 3x3 conv, BN+ELU heads)
    # separate (the authors', the default, DEFAULT_IS_REFERENCE): one backbone pass per image, so BatchNorm
    # statistics are per image | joint: one pass over both images
    pair_batchnorm: str = "separate"
    test_fine_search: str = "window"  # test-time fine NN: window (around the coarse NN) | full (whole fine map)
    # 16 (the paper: layer3) | 8 (layer3 dilated instead of strided, same weights): a 30x40 instead of 15x20 coarse
    # map at 240x320, for small training images (a training lever: conf/lever/stride8.yaml)
    coarse_stride: int = 16
    # at stride 8, what the coarse head reads: layer3 (dilated) | decoder (the decoder's stride-8 map; layer3 keeps
    # stride 16, so a training step costs about what stride 16's does)
    coarse_source: str = "layer3"
    # The test-time descriptor [w coarse, fine] / sqrt(w^2 + 1) of the two unit levels: 1 is the paper's plain
    # concatenation; below 1 leans on the fine level (docs/results/coarse-weight.md). Travels with the
    # checkpoint; training does not read it; `capslight-eval method.coarse_weight=...` overrides it.
    descriptor_coarse_weight: float = 1.0
    # What the backbone sees: imagenet (the paper: the ImageNet-normalised image) | instance (each image's channels
    # standardised over its own pixels first: invariant to a global gain and offset per channel, e.g. exposure;
    # a training lever: conf/lever/input_instance.yaml). In the network, so training and extraction agree;
    # travels with the checkpoint.
    input_norm: str = "imagenet"
    # capslight (pixel centres at integers, align_corners=False, w/2 normalisation, border padding of the sampled
    # descriptors) | reference (the authors': align_corners=True, (w-1)/2 normalisation, zero padding); both set
    # the decoder's up-sampling too (capslight.geometry). Travels with the checkpoint.
    pixel_convention: str = "capslight"


@dataclass
class TermsConfig:
    """Weights of the loss terms (``capslight.losses.terms``); null: the term is absent (not computed).

    One field per registered term (a test checks the two agree), so a misspelt term fails at compose time.
    """

    epipolar: float | None = None  # distance to the epipolar line (Sec. 3.1)
    cycle: float | None = None  # cycle consistency (Sec. 3.1; the paper's lambda = 0.1)
    gt_l2: float | None = None  # L2 to the ground-truth correspondence ("Ours supervised")
    triplet: float | None = None  # UCN-style triplet loss (the "Triplet loss" baseline)


TERM_NAMES = tuple(f.name for f in fields(TermsConfig))


@dataclass
class SupervisionConfig:
    # A label only (run names, tables, sweep folders): the terms below alone decide what is trained.
    name: str = "pose"
    terms: TermsConfig = field(default_factory=lambda: TermsConfig(epipolar=1.0, cycle=0.1))  # the paper
    reweight: bool = True  # 1/sigma weights, normalised to sum 1, detached (Eq. 5)
    coarse_weight: float = 1.0  # the loss applies at both levels
    fine_weight: float = 1.0
    # Queries whose coarse prediction is farther than this (pixels of the input image) from the epipolar line
    # are dropped from the fine-level loss: their fine window cannot contain the match, so the fine loss would
    # teach noise. null disables the mask.
    coarse_mask_px: float | None = 32.0
    # Queries whose epipolar line misses image 1 or whose F is degenerate are always dropped.
    triplet_margin: float = 1.0
    triplet_neg_radius_px: float = 16.0  # negatives are mined outside this radius of the true match
    triplet_num_neg: int = 1
    # Switches toward the authors' implementation (items 6-11 of docs/reference-differences.md,
    # capslight.losses.terms); the defaults are capslight's except DEFAULT_IS_REFERENCE's. One cycle weight
    # (terms.cycle) serves both levels, as in the authors' code (its w_cycle_fine option is read nowhere).
    masks: str = "capslight"  # capslight (coarse_mask_px above) | reference (the authors' masks of every pose term)
    fine_mask_frac: float = 0.125  # masks=reference: fine loss needs the coarse expectation < this * shorter side
    cycle_max_px: float | None = None  # cycle distances >= this (pixels) count 0 (the authors: 40); null: no limit
    cycle_weights: str = "epipolar"  # epipolar: the epipolar term's 1/sigma | reference: 1/(sigma * sigma_cycle)
    # batch (the authors', the default, DEFAULT_IS_REFERENCE): 1/sigma weights sum to 1 over the whole batch |
    # pair: per pair, then the pairs averaged
    weight_norm: str = "batch"
    std_floor: float = 1e-3  # sigma clamped at this before 1/sigma (the authors: 1e-10)
    scale_by_image_side: bool = False  # divide every pixel term by the longer image side (the authors)
    # smooth: sqrt(. + 1e-12) in the epipolar line's normal and the cycle distance | reference: the authors' line /
    # max(|normal|, 1e-8) and plain cycle norm (2e-10 of the loss in float64: docs/reference-differences.md)
    norm_guard: str = "smooth"


# Every switch toward the authors' implementation (the table of docs/reference-differences.md): the table's
# item -> {config key: the authors' value}. experiment=caps_paper sets all of them (conf/fidelity/all.yaml),
# +fidelity=<item> one item (the sweep conf/experiment/fidelity.yaml); tests/test_fidelity.py checks all three and
# the doc against this list. Item 2 (the pixel convention) is in PAPER_SWITCHES below; item 12 needs no switch.
REFERENCE_SWITCHES: dict[str, dict[str, Any]] = {
    "matching": {"model.matching.normalize": False, "model.matching.temperature": 1.0},  # 1
    "std_mode": {"model.matching.std_mode": "reference"},  # 3
    "cycle_path": {"model.matching.cycle": "reference"},  # 4
    "window": {"model.matching.window": "reference"},  # 5
    "loss_masks": {"supervision.masks": "reference"},  # 6
    "cycle_max": {"supervision.cycle_max_px": 40.0},  # 7
    "cycle_weights": {"supervision.cycle_weights": "reference"},  # 8
    "weight_norm": {"supervision.weight_norm": "batch"},  # 9
    "std_floor": {"supervision.std_floor": 1e-10},  # 10
    "image_side": {"supervision.scale_by_image_side": True},  # 11
    "decoder": {"model.decoder": "reference"},  # 13
    "pair_batchnorm": {"model.pair_batchnorm": "separate"},  # 14
    "query_pruning": {"data.query_pruning": "reference"},  # 15
    "test_fine_search": {"model.test_fine_search": "full"},  # 16
}

# The items whose authors' value is the default: the fidelity sweep (docs/results/fidelity.md) found each
# of them no worse alone and the four together better than capslight's values, over three seeds each. The sweeps'
# baseline (conf/sweep_baseline/a19512b.yaml, used by experiment=fidelity and experiment=levers) keeps their
# capslight values, CAPSLIGHT_VALUES, so that the measured tables reproduce.
DEFAULT_IS_REFERENCE: tuple[str, ...] = ("cycle_path", "weight_norm", "pair_batchnorm", "query_pruning")

CAPSLIGHT_VALUES: dict[str, Any] = {
    "model.matching.cycle": "capslight",
    "supervision.weight_norm": "pair",
    "model.pair_batchnorm": "joint",
    "data.query_pruning": "exact",
}

# The differences outside the fidelity sweep ("the later differences" of docs/reference-differences.md): the key
# -> the authors' value.
# experiment=caps_paper sets each of them itself; conf/fidelity/all.yaml and the sweep (experiment=fidelity) do not,
# so that the sweep's measured table reproduces. The defaults stay capslight's.
PAPER_SWITCHES: dict[str, Any] = {
    "model.pixel_convention": "reference",  # item 2 of docs/reference-differences.md
    "model.matching.variance": "one_pass",
    "model.backbone.weights": "imagenet_v1",
    "model.channels_last": False,  # the authors' NCHW: their convolutions' summation order, and faster in fp32 on a CPU
    "trainer.precision": "32-true",
    "supervision.norm_guard": "reference",
}


@dataclass
class AblationConfig:
    name: str = "none"  # a label (Sec. 4.3: none | from_scratch | no_c2f | no_cycle | no_reweight)
    # Terms of the supervision this ablation removes. Each must be one the supervision has: removing an absent
    # term would train the unablated model under the ablation's name, so validate() refuses it.
    drop_terms: list[str] = field(default_factory=list)


@dataclass
class ColorJitterConfig:
    brightness: float = 1.0  # the paper's (strong) jitter
    contrast: float = 1.0
    saturation: float = 1.0
    hue: float = 0.4
    p: float = 1.0  # probability a pair is jittered (each image independently)


@dataclass
class DataConfig:
    root: str = "data/synth"  # a folder with train/ val/ test/ shard folders, or see the globs below
    train_shards: str = "${data.root}/train/*.h5"
    # More training shard globs, pooled with train_shards (each must match; the lever synth_mix: the default pairs
    # and their rolled-and-zoomed renders). Validation and test never read them.
    extra_train_shards: list[str] = field(default_factory=list)
    val_shards: str = "${data.root}/val/*.h5"
    test_shards: str = "${data.root}/test/*.h5"
    image_size: list[int] = field(default_factory=lambda: [240, 320])  # H, W fed to the network
    num_queries: int = 500
    sift_fraction: float = 0.9  # the rest random
    batch_size: int = 4
    num_workers: int = 0
    color_jitter: ColorJitterConfig = field(default_factory=ColorJitterConfig)
    augment: bool = True  # colour jitter on the train split
    max_bad_fraction: float = 0.01  # more bad samples than this stops the run, naming the shards
    max_val_pairs: int | None = None
    max_rotation_deg: float | None = None  # drop pairs with a larger relative rotation (MegaDepth: 80)
    depth_rel_tol: float = 0.05  # ground truth from depth: max relative depth disagreement in view 1 (occlusion)
    # reference (the authors' loose corner/diagonal and depth-range test; the default, DEFAULT_IS_REFERENCE) |
    # exact (the epipolar line crosses image 1)
    query_pruning: str = "reference"


@dataclass
class OptimConfig:
    lr: float = 1e-4
    weight_decay: float = 0.0
    lr_step: int = 80_000  # StepLR step in optimizer steps (the reference halves every 80k iterations)
    lr_gamma: float = 0.5
    # Training levers, off by default (capslight.training.levers has the closed forms; conf/lever/):
    schedule: str = "step"  # step: x lr_gamma every lr_step steps | cosine: down to min_lr_frac * lr at max_steps
    warmup_steps: int = 0  # linear warm-up: step s < warmup_steps runs at lr * (s + 1) / warmup_steps
    min_lr_frac: float = 0.0  # schedule=cosine: the final lr as a fraction of lr
    # null: off | d in (0, 1): an exponential moving average of the weights (decay min(d, (1 + k) / (10 + k)) at
    # the k-th update), used for validation, the learning curve, the post-training evaluation and as the
    # checkpoint's `net.*` weights (CAPS.from_checkpoint); the trained weights travel beside them for a resume.
    ema_decay: float | None = None


@dataclass
class CurriculumConfig:
    """A fine-window curriculum (a lever): wide early, ``model.matching.window_frac`` (the paper's 1/8) later."""

    window_frac_start: float | None = None  # null: off | the window_frac of step 0, linearly to the model's ...
    steps: int = 0  # ... at this step (and after it); validation always uses the model's window_frac
    # A switch of what the backbone reads (a training lever): null: off | imagenet | instance: model.input_norm for the
    # steps before input_norm_switch_step, this one from that step on (with trainer.max_time, from the same fraction
    # of the time budget if that comes first: capslight.training.levers). The checkpoints saved after the switch
    # store it as their model.input_norm, so extraction, export and init_from read what the network was trained on.
    input_norm_to: str | None = None
    input_norm_switch_step: int = 0


@dataclass
class TrainerConfig:
    accelerator: str = "auto"
    devices: Any = "auto"
    num_nodes: int = 1
    strategy: str = "auto"
    # auto: bf16-mixed where the hardware has native bf16 (CUDA with bf16, a CPU with AVX512-BF16 or AMX), else
    # fp16 (older CUDA) or fp32 (capslight.training.precision); any Lightning precision string is passed through
    precision: str = "auto"
    max_steps: int = 2000
    # a wall-clock budget for the training loop, "DD:HH:MM:SS" (Lightning's Timer; validation and the learning curve
    # count, the evaluation after it does not): the run stops at the step it reaches, evaluates, and results.json
    # says `stopped_by: max_time`. null: none
    max_time: str | None = None
    max_epochs: int = -1
    val_check_interval: Any = 500
    check_val_every_n_epoch: int | None = None
    limit_val_batches: Any = 1.0
    limit_train_batches: Any = 1.0
    log_every_n_steps: int = 10
    gradient_clip_val: float | None = None
    accumulate_grad_batches: int = 1
    deterministic: bool = False
    fast_dev_run: Any = False
    enable_progress_bar: bool = True
    num_sanity_val_steps: int = 0


@dataclass
class LoggerConfig:
    name: str = "wandb"  # wandb | csv | tensorboard | none
    project: str = "capslight"
    offline: bool = True  # wandb: offline unless asked, so it needs no account or network; `wandb sync` later
    group: str | None = None
    tags: list[str] = field(default_factory=list)
    figure_every_n_steps: int = 500  # correspondence/epipolar-line figure (paper Figs. 1-2)


# `logger.name` -> the loggers it makes (capslight.training.builders builds them). A CSV copy of every metric
# always, so results never depend on a dashboard.
LOGGER_SETS: dict[str, tuple[str, ...]] = {
    "wandb": ("wandb", "csv"), "tensorboard": ("tensorboard", "csv"), "csv": ("csv",), "none": ()}


@dataclass
class CallbacksConfig:
    checkpoint_monitor: str = "val/epipolar_px"
    checkpoint_mode: str = "min"
    save_last: bool = True
    save_top_k: int = 1
    every_n_train_steps: int | None = None
    save_on_signal: bool = True  # SIGTERM/SIGINT save a checkpoint before exiting (SLURM preemption)
    max_consecutive_nonfinite: int = 5  # non-finite losses in a row stop the run


@dataclass
class PathsConfig:
    root_dir: str = "."
    output_dir: str = "${hydra:runtime.output_dir}"
    log_dir: str = "${paths.output_dir}"


@dataclass
class EvalAfterTrainConfig:
    enabled: bool = True  # evaluate the best checkpoint on the test split against SIFT at the same keypoints
    # which: best (by callbacks.checkpoint_monitor) | last (the final weights: a recipe whose length is fixed by
    # measurement, or whose last steps are the point, e.g. a curriculum.input_norm_to switch)
    checkpoint: str = "best"
    max_pairs: int | None = None
    num_keypoints: int = 1024
    thresholds: list[float] = field(default_factory=lambda: [1.0, 3.0, 5.0])
    # also rows for the coarse-only and fine-only descriptors (caps[coarse], caps[fine]): what each level adds
    # (on by default: on a short CPU run the two levels are far from equally trained)
    per_level: bool = True
    # The learning curve (training/curve.py): validation MMA at SIFT keypoints of the current (EMA) weights every
    # N steps, with SIFT's value, logged as curve/* and drawn in learning_curve.png. null: the validation
    # interval (when it is a step count; else the steps between validations); 0: off.
    curve_every_n_steps: int | None = None
    curve_pairs: int = 20  # the first pairs of the val split (with depth)
    curve_num_keypoints: int = 512
    # the shards the curve scores (a glob; they need depth): null: data.val_shards. A run whose validation split has
    # no depth (SfM poses of photos) draws its curve on another split with depth, e.g. the embedded val split.
    curve_shards: str | None = None


@dataclass
class TrainConfig:
    model: ModelConfig = field(default_factory=ModelConfig)
    # No terms in the schema: conf/supervision/*.yaml gives them (a default here would be merged with, not
    # replaced by, the group's terms: `supervision=gt_l2` would keep the epipolar term).
    supervision: SupervisionConfig = field(default_factory=lambda: SupervisionConfig(terms=TermsConfig()))
    ablation: AblationConfig = field(default_factory=AblationConfig)
    data: DataConfig = field(default_factory=DataConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    trainer: TrainerConfig = field(default_factory=TrainerConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    callbacks: CallbacksConfig = field(default_factory=CallbacksConfig)
    paths: PathsConfig = field(default_factory=PathsConfig)
    evaluation: EvalAfterTrainConfig = field(default_factory=EvalAfterTrainConfig)
    task_name: str = "train"
    experiment_name: str = "default"
    seed: int = 0
    # null | last (the newest last.ckpt of this run folder or its siblings) | a path. A resumed run writes into its
    # own new folder and refuses a config that differs from the checkpoint's (capslight.training.resume).
    ckpt_path: str | None = None
    # Keys (or prefixes: `data`) a resume may change beyond the free ones (run length, logging, paths);
    # `data.fingerprint`: the content under data.root, which a resume otherwise must find unchanged.
    resume_allow_config_change: list[str] = field(default_factory=list)
    # The value `capslight-train` returns to a Hydra sweeper: a key of the post-training evaluation's metrics.
    optimized_metric: str | None = "caps/mma@3"
    # A checkpoint whose network weights start this run (fine-tuning, experiment=finetune): weights only, a fresh
    # optimizer and schedule (training/init_from.py). Ignored when ckpt_path resumes a run (that restores all).
    # A capslight weights file works too; `pretrained` names the weights that ship with the package.
    init_from: str | None = None
    # With init_from the network is the checkpoint's: its `model` section replaces the run's (each key that changes
    # is logged). Keys listed here (model.input_norm, or a prefix: model.matching) keep the run's value instead.
    init_model_from_run: list[str] = field(default_factory=list)
    train: bool = True


def cfg_get(cfg: Any, key: str, default: Any = None) -> Any:
    """``key`` of a config given as a dataclass, a DictConfig or a plain dict, with a default for optional fields."""
    if isinstance(cfg, dict):
        return cfg.get(key, default)
    return getattr(cfg, key, default)


def conf_search_path() -> str:
    """Hydra's ``config_path`` for the command-line tools: ``$CAPSLIGHT_CONF``, else the repository's ``conf/`` when
    running from a source checkout (an editable install), else the copy the wheel carries (``capslight/_conf``)."""
    env = os.environ.get("CAPSLIGHT_CONF")
    if env:
        return env
    src = Path(__file__).resolve().parents[2] / "conf"
    return str(src) if (src / "train.yaml").is_file() else "pkg://capslight._conf"


def register_configs() -> None:
    """Register the schema with Hydra's ConfigStore (idempotent)."""
    cs = ConfigStore.instance()
    cs.store(name="train_schema", node=TrainConfig)


def validate(cfg: DictConfig | TrainConfig) -> None:
    """Semantic checks that run before any data is read. Raises ``ValueError`` naming the key."""
    c = cfg
    errors: list[str] = []
    if c.model.backbone.name not in BACKBONES:
        errors.append(f"model.backbone.name={c.model.backbone.name!r} is not one of {BACKBONES}")
    if c.model.matching.similarity not in ("correlation", "neg_distance"):
        errors.append(f"model.matching.similarity={c.model.matching.similarity!r} is not correlation|neg_distance")
    if c.model.matching.window_center not in ("argmax", "expectation"):
        errors.append(f"model.matching.window_center={c.model.matching.window_center!r} is not argmax|expectation")
    if not 0 < c.model.matching.window_frac <= 1:
        errors.append(f"model.matching.window_frac={c.model.matching.window_frac} must be in (0, 1] (the window "
                      "cannot be larger than the fine map)")
    if not 0 < c.model.matching.temperature < math.inf:
        errors.append(f"model.matching.temperature={c.model.matching.temperature} must be a finite number > 0")
    if c.model.matching.window_impl not in ("auto", "dense", "lowmem"):
        errors.append(f"model.matching.window_impl={c.model.matching.window_impl!r} is not auto|dense|lowmem")
    if c.model.matching.window_dense_max_elems < 0:
        errors.append(f"model.matching.window_dense_max_elems={c.model.matching.window_dense_max_elems} must be "
                      ">= 0")
    from capslight.models.backbone import COARSE_STRIDES  # here: it loads torch

    if c.model.coarse_stride not in COARSE_STRIDES:
        errors.append(f"model.coarse_stride={c.model.coarse_stride} is not one of {'|'.join(map(str, COARSE_STRIDES))}")
    elif c.model.coarse_stride != 16 and cfg_get(c.supervision.terms, "triplet") is not None:
        # losses/terms.py samples the triplet term's coarse map at the fixed stride 16
        errors.append(f"model.coarse_stride={c.model.coarse_stride}: the triplet term supports only stride 16")
    if c.model.pixel_convention not in ("capslight", "reference"):
        errors.append(f"model.pixel_convention={c.model.pixel_convention!r} is not one of capslight|reference")
    if c.model.matching.variance not in ("two_pass", "one_pass"):
        errors.append(f"model.matching.variance={c.model.matching.variance!r} is not one of two_pass|one_pass")
    elif c.model.matching.variance == "one_pass" and c.model.matching.std_mode != "reference":
        errors.append("model.matching.variance=one_pass is the authors' form of std_mode=reference; "
                      f"model.matching.std_mode={c.model.matching.std_mode!r}")
    if c.model.input_norm not in ("imagenet", "instance"):
        errors.append(f"model.input_norm={c.model.input_norm!r} is not one of imagenet|instance")
    if c.model.coarse_source not in ("layer3", "decoder"):
        errors.append(f"model.coarse_source={c.model.coarse_source!r} is not one of layer3|decoder")
    elif c.model.coarse_source == "decoder" and c.model.coarse_stride != 8:
        errors.append(f"model.coarse_source=decoder needs model.coarse_stride=8 (got {c.model.coarse_stride})")
    try:
        check_coarse_weight("model.descriptor_coarse_weight", c.model.descriptor_coarse_weight)
    except ValueError as e:
        errors.append(str(e))
    errors += _supervision_errors(c.supervision, c.ablation)
    errors += _reference_switch_errors(c)
    if not 0 < c.optim.lr < math.inf:  # written so that NaN fails too (every comparison with NaN is False)
        errors.append(f"optim.lr={c.optim.lr} must be a finite number > 0")
    if not 0 <= c.optim.weight_decay < math.inf:
        errors.append(f"optim.weight_decay={c.optim.weight_decay} must be a finite number >= 0")
    if c.optim.lr_step <= 0 or not 0 < c.optim.lr_gamma <= 1:
        errors.append(f"optim.lr_step={c.optim.lr_step} must be > 0 and optim.lr_gamma={c.optim.lr_gamma} in (0, 1]")
    errors += _lever_errors(c)
    size = list(c.data.image_size)
    if len(size) != 2:
        errors.append(f"data.image_size={size} must be [H, W] (two values: height, width)")
        size = [256, 256]  # go on with the other checks
    h, w = size
    if h < 32 or w < 32 or h % 16 or w % 16:
        errors.append(f"data.image_size={size} must be multiples of 16, at least 32")
    cj = c.data.color_jitter
    for k in ("brightness", "contrast", "saturation"):
        if not 0 <= getattr(cj, k) < math.inf:
            errors.append(f"data.color_jitter.{k}={getattr(cj, k)} must be >= 0")
    if not 0 <= cj.hue <= 0.5:
        errors.append(f"data.color_jitter.hue={cj.hue} must be in [0, 0.5] (a fraction of the hue circle)")
    if not 0 <= cj.p <= 1:
        errors.append(f"data.color_jitter.p={cj.p} must be in [0, 1]")
    errors += _trainer_errors(c.trainer)
    if c.data.num_queries <= 0:
        errors.append(f"data.num_queries={c.data.num_queries} must be > 0")
    if any(not str(g).strip() for g in c.data.extra_train_shards):  # "" would mean the working folder
        errors.append(f"data.extra_train_shards={list(c.data.extra_train_shards)} has an empty entry")
    if c.data.query_pruning not in ("exact", "reference"):
        errors.append(f"data.query_pruning={c.data.query_pruning!r} must be exact|reference")
    if not 0 <= c.data.sift_fraction <= 1:
        errors.append(f"data.sift_fraction={c.data.sift_fraction} must be in [0, 1]")
    if c.data.batch_size <= 0:
        errors.append(f"data.batch_size={c.data.batch_size} must be > 0")
    if not 0 <= c.data.max_bad_fraction <= 1:
        errors.append(f"data.max_bad_fraction={c.data.max_bad_fraction} must be in [0, 1]")
    if not 0 < c.data.depth_rel_tol < math.inf:
        errors.append(f"data.depth_rel_tol={c.data.depth_rel_tol} must be a finite number > 0")
    if c.data.max_rotation_deg is not None and not 0 < c.data.max_rotation_deg < math.inf:
        errors.append(f"data.max_rotation_deg={c.data.max_rotation_deg} must be > 0 (degrees) or null")
    if c.logger.name not in LOGGER_SETS:
        errors.append(f"logger.name={c.logger.name!r} is not {'|'.join(LOGGER_SETS)}")
    fine_hw = (h // 4, w // 4)
    frac = c.model.matching.window_frac
    win = max(1, round(min(fine_hw) * frac)) if 0 < frac <= 1 else 1  # else named above
    if win > min(fine_hw):
        errors.append(f"fine window {win} is larger than the fine map {fine_hw}")
    named = "\n".join(errors)
    errors += [e for key, e in _nonfinite_errors(c) if f"{key}=" not in named]  # each key named once
    if errors:
        raise ValueError("invalid config:\n  " + "\n  ".join(errors))


def _float_leaves(node: Any, prefix: str = ""):
    """``(dotted key, value)`` for each float of a config given as a DictConfig, a dataclass or plain containers,
    lists included (``evaluation.thresholds.1``). A leaf whose interpolation cannot be resolved here (e.g.
    ``${hydra:...}`` outside a Hydra run) is skipped: it is no number."""
    from dataclasses import is_dataclass

    from omegaconf import ListConfig

    if isinstance(node, DictConfig | dict):
        keys = list(node.keys())
    elif isinstance(node, ListConfig | list | tuple):
        keys = list(range(len(node)))
    elif is_dataclass(node):
        keys = [f.name for f in fields(node)]
    else:
        if isinstance(node, float):
            yield prefix[:-1], node
        return
    for k in keys:
        try:
            v = getattr(node, k) if is_dataclass(node) else node[k]
        except Exception:  # an unresolvable interpolation
            continue
        yield from _float_leaves(v, f"{prefix}{k}.")


def _nonfinite_errors(c: Any) -> list[tuple[str, str]]:
    """``(key, message)`` for every float of the config that is NaN or infinite: no hyper-parameter means
    anything at either (null switches a quantity off), and NaN passes a range check that compares, then fails
    inside training with a message that names no key."""
    return [(k, f"{k}={v} must be a finite number") for k, v in _float_leaves(c) if not math.isfinite(v)]


def _lever_errors(c: Any) -> list[str]:
    """The training levers (lr schedule, EMA, window curriculum) and the learning curve."""
    errors = []
    o = c.optim
    if o.schedule not in ("step", "cosine"):
        errors.append(f"optim.schedule={o.schedule!r} is not step|cosine")
    elif o.schedule == "cosine" and c.trainer.max_steps < 1:
        errors.append(f"optim.schedule=cosine decays to trainer.max_steps, which is {c.trainer.max_steps}: set it")
    if o.warmup_steps < 0:
        errors.append(f"optim.warmup_steps={o.warmup_steps} must be >= 0")
    if not 0 <= o.min_lr_frac <= 1:
        errors.append(f"optim.min_lr_frac={o.min_lr_frac} must be in [0, 1]")
    if o.ema_decay is not None and not 0 < o.ema_decay < 1:
        errors.append(f"optim.ema_decay={o.ema_decay} must be in (0, 1) or null")
    cur = cfg_get(c, "curriculum")
    if cur is not None and cur.window_frac_start is not None:
        if not 0 < cur.window_frac_start <= 1:
            errors.append(f"curriculum.window_frac_start={cur.window_frac_start} must be in (0, 1] or null")
        if cur.steps < 1:
            errors.append(f"curriculum.steps={cur.steps} must be >= 1 when curriculum.window_frac_start is set")
        if not c.model.coarse_to_fine:
            errors.append("curriculum.window_frac_start: a single-scale net (model.coarse_to_fine=false) has no "
                          "fine window")
    if cur is not None and cfg_get(cur, "input_norm_to") is not None:
        at, steps = cur.input_norm_switch_step, c.trainer.max_steps
        if cur.input_norm_to not in ("imagenet", "instance"):
            errors.append(f"curriculum.input_norm_to={cur.input_norm_to!r} is not one of imagenet|instance|null")
        elif cur.input_norm_to == c.model.input_norm:
            errors.append(f"curriculum.input_norm_to={cur.input_norm_to!r} is model.input_norm already: nothing "
                          "to switch to (null turns the switch off)")
        if steps < 1:
            errors.append("curriculum.input_norm_to: the switch is placed by trainer.max_steps, which is "
                          f"{steps}: set it")
        elif not 0 < at < steps:
            errors.append(f"curriculum.input_norm_switch_step={at} must be in (0, trainer.max_steps={steps}): "
                          "move it inside the run, or turn the switch off (curriculum.input_norm_to=null)")
    e = c.evaluation
    if cfg_get(e, "checkpoint", "best") not in ("best", "last"):
        errors.append(f"evaluation.checkpoint={e.checkpoint!r} is not one of best|last")
    if e.curve_every_n_steps is not None and e.curve_every_n_steps < 0:
        errors.append(f"evaluation.curve_every_n_steps={e.curve_every_n_steps} must be >= 0 (0: off) or null")
    if e.curve_pairs < 1 or e.curve_num_keypoints < 8:
        errors.append(f"evaluation.curve_pairs={e.curve_pairs} must be >= 1 and evaluation.curve_num_keypoints="
                      f"{e.curve_num_keypoints} >= 8")
    return errors


def _trainer_errors(t: Any) -> list[str]:
    """The trainer's counts and intervals (Lightning would fail on them only after start, or divide by zero)."""
    errors = []
    vci = t.val_check_interval
    if isinstance(vci, bool) or not isinstance(vci, int | float):
        errors.append(f"trainer.val_check_interval={vci!r} must be a number of steps (int) or a fraction (float)")
    elif isinstance(vci, int) and vci < 1 or isinstance(vci, float) and not 0 < vci <= 1:
        errors.append(f"trainer.val_check_interval={vci} must be a step count >= 1 or a fraction in (0, 1]")
    for k in ("accumulate_grad_batches", "log_every_n_steps", "num_nodes"):
        if getattr(t, k) < 1:
            errors.append(f"trainer.{k}={getattr(t, k)} must be >= 1")
    if t.max_steps == 0 or t.max_steps < -1:
        errors.append(f"trainer.max_steps={t.max_steps} must be >= 1 (or -1: no step limit)")
    if t.check_val_every_n_epoch is not None and t.check_val_every_n_epoch < 1:
        errors.append(f"trainer.check_val_every_n_epoch={t.check_val_every_n_epoch} must be >= 1 or null")
    if t.gradient_clip_val is not None and t.gradient_clip_val < 0:
        errors.append(f"trainer.gradient_clip_val={t.gradient_clip_val} must be >= 0 or null")
    if t.max_time is not None and max_time_seconds(t.max_time) is None:
        errors.append(f"trainer.max_time={t.max_time!r} must be DD:HH:MM:SS (e.g. 00:00:15:30) with a positive "
                      "total, or null")
    return errors


def max_time_seconds(value: Any) -> float | None:
    """Seconds of a ``trainer.max_time`` string ``DD:HH:MM:SS`` (Lightning's format); None when it is not one."""
    parts = str(value).split(":")
    if len(parts) != 4 or not all(p.isdigit() for p in parts):
        return None
    d, h, m, sec = (int(p) for p in parts)
    total = ((d * 24 + h) * 60 + m) * 60 + sec
    return float(total) if total > 0 else None


def _supervision_errors(sup: Any, ablation: Any) -> list[str]:
    """The terms: weights finite and >= 0, at least one left after the ablation, and every term the ablation
    drops present in the supervision (else the ablation is a no-op under its name)."""
    terms = {k: cfg_get(sup.terms, k) for k in TERM_NAMES}
    have = [k for k, v in terms.items() if v is not None]
    errors = [f"supervision.terms.{k}={v} must be a finite weight >= 0" for k, v in terms.items()
              if v is not None and not 0 <= v < float("inf")]
    drop = list(cfg_get(ablation, "drop_terms", None) or [])
    for k in drop:
        if k not in TERM_NAMES:
            errors.append(f"ablation.drop_terms: {k!r} is not a loss term (one of {TERM_NAMES})")
        elif k not in have:
            errors.append(f"ablation.drop_terms: ablation {ablation.name!r} removes the {k!r} term, which "
                          f"supervision {sup.name!r} does not have (its terms: {', '.join(have) or 'none'}): it "
                          "would train the unablated model")
    if not [k for k in have if k not in drop]:
        errors.append(f"supervision.terms: supervision {sup.name!r} has no loss term left (terms: {have}, "
                      f"ablation.drop_terms: {drop})")
    return errors


def _reference_switch_errors(c: Any) -> list[str]:
    """The model's reference-fidelity switches (docs/reference-differences.md)."""
    errors = []
    choices = {"model.matching.std_mode": (c.model.matching.std_mode, ("total_px", "reference")),
               "model.matching.cycle": (c.model.matching.cycle, ("capslight", "reference")),
               "model.matching.window": (c.model.matching.window, ("grid", "reference")),
               "model.decoder": (c.model.decoder, ("light", "reference")),
               "model.pair_batchnorm": (c.model.pair_batchnorm, ("joint", "separate")),
               "model.test_fine_search": (c.model.test_fine_search, ("window", "full")),
               "supervision.masks": (c.supervision.masks, ("capslight", "reference")),
               "supervision.cycle_weights": (c.supervision.cycle_weights, ("epipolar", "reference")),
               "supervision.weight_norm": (c.supervision.weight_norm, ("pair", "batch")),
               "supervision.norm_guard": (c.supervision.norm_guard, ("smooth", "reference"))}
    for key, (value, allowed) in choices.items():
        if value not in allowed:
            errors.append(f"{key}={value!r} is not one of {'|'.join(allowed)}")
    sup = c.supervision
    if not 0 < sup.fine_mask_frac <= 1:
        errors.append(f"supervision.fine_mask_frac={sup.fine_mask_frac} must be in (0, 1]")
    if sup.cycle_max_px is not None and not 0 < sup.cycle_max_px < math.inf:
        errors.append(f"supervision.cycle_max_px={sup.cycle_max_px} must be > 0 or null")
    for k in ("coarse_weight", "fine_weight"):
        if not 0 <= getattr(sup, k) < math.inf:
            errors.append(f"supervision.{k}={getattr(sup, k)} must be a finite weight >= 0")
    if sup.coarse_mask_px is not None and not 0 < sup.coarse_mask_px < math.inf:
        errors.append(f"supervision.coarse_mask_px={sup.coarse_mask_px} must be > 0 (pixels) or null")
    if not 0 < sup.std_floor < math.inf:
        errors.append(f"supervision.std_floor={sup.std_floor} must be > 0")
    if c.model.matching.window == "reference" and 0 < c.model.matching.window_frac <= 1:
        fh, fw = c.data.image_size[0] // 4, c.data.image_size[1] // 4
        f = c.model.matching.window_frac
        if min(int(f * fh), int(f * fw)) < 2:
            errors.append(f"model.matching.window=reference: window_frac={f} gives {int(f * fh)}x{int(f * fw)} "
                          f"samples on the {fh}x{fw} fine map of data.image_size; at least 2 per side")
    return errors


__all__ = [
    "BackboneConfig", "MatchingConfig", "ModelConfig", "TermsConfig", "SupervisionConfig", "AblationConfig",
    "DataConfig", "ColorJitterConfig", "OptimConfig", "CurriculumConfig", "TrainerConfig", "LoggerConfig",
    "CallbacksConfig", "PathsConfig",
    "EvalAfterTrainConfig", "TrainConfig", "cfg_get", "register_configs", "validate", "MISSING", "TERM_NAMES",
    "conf_search_path", "LOGGER_SETS", "max_time_seconds", "PAPER_SWITCHES",
]
