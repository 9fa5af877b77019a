"""The training config's schema: plain dataclasses, one per section of ``conf/train.yaml``.

``conf/train.yaml`` starts its defaults list with ``train_schema`` (:class:`TrainConfig`, registered with Hydra by
:mod:`capslight.config.store`), so every YAML file of every group is merged *into* these dataclasses: an unknown key
(a misspelt override or a typo in a YAML file) or a value of the wrong type fails at compose time with a message
naming the key and the dataclass. Semantic checks that a type cannot express (a negative lr, an unknown backbone)
are in :mod:`capslight.config.validation`.

Neither Hydra nor OmegaConf is imported here: the models and losses take these dataclasses (or plain mappings with
their keys) and stay free of both.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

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
    # null: all of the ResNet's layer3 blocks (the paper's) | n: its first n only (a speed lever: layer3 at stride 8
    # is the costliest stage of the network, docs/results/fp32.md)
    layer3_blocks: int | None = None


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
    # except where the fidelity sweep measured the authors' value better (DEFAULT_IS_REFERENCE of
    # capslight.config.reference).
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
    # map at 240x320, for small training images (a training lever: conf/research/lever/stride8.yaml)
    coarse_stride: int = 16
    # at stride 8, what the coarse head reads: layer3 (dilated) | decoder (the decoder's stride-8 map; layer3 keeps
    # stride 16, so a training step costs about what stride 16's does)
    coarse_source: str = "layer3"
    # The test-time descriptor [w coarse, fine] / sqrt(w^2 + 1) of the two unit levels: 1 is the paper's plain
    # concatenation; below 1 leans on the fine level (docs/results/coarse-weight.md). Travels with the
    # checkpoint; training does not read it; `capslight-eval method.coarse_weight=...` overrides it.
    descriptor_coarse_weight: float = 1.0
    # The test-time descriptor pyramid: each image described at these input scales (relative to the size it is given
    # at) and the descriptors fused level by level (CAPSNet.fuse_scales); [1.0] is the paper's one pass. Travels
    # with the checkpoint; training does not read it; `capslight-eval method.scales=[...]` overrides it.
    descriptor_scales: list[float] = field(default_factory=lambda: [1.0])
    # What the backbone sees: imagenet (the paper: the ImageNet-normalised image) | instance (each image's channels
    # standardised over its own pixels first: invariant to a global gain and offset per channel, e.g. exposure;
    # a training lever: conf/research/lever/input_instance.yaml). In the network, so training and extraction agree;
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
    # Training levers, off by default (capslight.training.levers has the closed forms; conf/research/lever/):
    # step: x lr_gamma every lr_step steps | cosine: down to min_lr_frac * lr at max_steps | cooldown: constant, then
    # linearly down to min_lr_frac * lr over the last cooldown_frac of the run, by steps or, with trainer.max_time,
    # by the time budget if that is further along (warm-up, stable, decay)
    schedule: str = "step"
    warmup_steps: int = 0  # linear warm-up: step s < warmup_steps runs at lr * (s + 1) / warmup_steps
    min_lr_frac: float = 0.0  # schedule=cosine|cooldown: the final lr as a fraction of lr
    cooldown_frac: float = 0.2  # schedule=cooldown: the share of the run (steps or time budget) the decay takes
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
    # Progressive resizing (a training lever): null: off | [H, W]: the training images of the steps before
    # image_size_switch_step are loaded at this size, data.image_size from that step on (with trainer.max_time, from
    # the same fraction of the time budget if that comes first, as input_norm_switch_step). Validation, the learning
    # curve and the test split are not resized. The switch reaches the loader one prefetched batch late.
    image_size_start: list[int] | None = None
    image_size_switch_step: int = 0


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


