"""Every config group composes with every value into the typed schema; misspelt or mistyped keys fail loudly."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

from capslight.config import TrainConfig, max_time_seconds, register_configs, validate
from tests.conftest import CONF_DIR

register_configs()


def _compose(overrides: list[str]):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="train", overrides=["paths.output_dir=/tmp/capslight-test", *overrides])


def _group_values(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))


GROUPS = ["model", "model/backbone", "supervision", "ablation", "data", "trainer", "logger", "callbacks", "paths",
          "experiment", "research", "debug"]
# experiment/ holds the product's recipes; the research sweeps, their one-change groups and their baseline are
# under research/ (research=levers, research=fidelity, +research/lever=<name>, +research/fidelity=<item>).
PRODUCT_EXPERIMENTS = ["ablate", "caps_paper", "cpu_default", "finetune", "real", "train_long"]
RESEARCH = {"research": ["fidelity", "levers"], "research/baseline": ["capslight_values"]}


def test_every_group_exists():
    for g in GROUPS + ["hydra"]:
        assert (CONF_DIR / g).is_dir(), g
        assert _group_values(g), f"group {g} has no values"


def test_experiment_holds_the_product_recipes_and_research_the_sweeps():
    assert _group_values("experiment") == PRODUCT_EXPERIMENTS
    for group, values in RESEARCH.items():
        assert _group_values(group) == values, group
    assert _group_values("research/lever") and _group_values("research/fidelity")
    assert sorted(p.name for p in CONF_DIR.iterdir() if p.is_dir() and p.name in ("lever", "fidelity",
                                                                                   "sweep_baseline")) == []


@pytest.mark.parametrize("group", GROUPS)
def test_every_value_of_every_group_composes(group):
    for value in _group_values(group):
        cfg = _compose([f"{group}={value}"])
        assert OmegaConf.get_type(cfg) is TrainConfig
        validate(cfg)


def _terms(cfg) -> dict:
    return {k: v for k, v in OmegaConf.to_container(cfg.supervision.terms).items() if v is not None}


def test_config_values_reach_the_schema():
    cfg = _compose(["supervision=gt_l2", "ablation=no_c2f", "model/backbone=resnet50"])
    assert cfg.supervision.name == "gt_l2" and _terms(cfg) == {"gt_l2": 1.0}  # no epipolar term merged in
    assert cfg.ablation.name == "no_c2f" and cfg.model.coarse_to_fine is False
    assert cfg.model.backbone.name == "resnet50"
    cfg = _compose([])
    assert _terms(cfg) == {"epipolar": 1.0, "cycle": 0.1}
    cfg = _compose(["ablation=no_cycle"])
    assert list(cfg.ablation.drop_terms) == ["cycle"] and _terms(cfg) == {"epipolar": 1.0, "cycle": 0.1}
    cfg = _compose(["supervision=gt_l2", "ablation=no_reweight"])
    assert cfg.supervision.reweight is False and cfg.supervision.name == "gt_l2"
    # adding a term to a supervision really adds it (not merely a weight of a term the name does not compute)
    cfg = _compose(["supervision.terms.gt_l2=1.0"])
    assert _terms(cfg) == {"epipolar": 1.0, "cycle": 0.1, "gt_l2": 1.0}


def test_the_supervision_recipes_train_what_they_say():
    from capslight.losses import build_loss

    want = {"pose": {"epipolar": 1.0, "cycle": 0.1}, "gt_l2": {"gt_l2": 1.0}, "triplet": {"triplet": 1.0},
            "pose_gt": {"epipolar": 1.0, "cycle": 0.1, "gt_l2": 1.0}}
    assert set(_group_values("supervision")) == set(want)
    for name, terms in want.items():
        cfg = _compose([f"supervision={name}"])
        assert build_loss(cfg.supervision).terms == terms, name
    cfg = _compose(["ablation=no_cycle"])
    assert build_loss(cfg.supervision, drop_terms=cfg.ablation.drop_terms).terms == {"epipolar": 1.0}


@pytest.mark.parametrize(
    "overrides, needle",
    [
        (["supervision=gt_l2", "ablation=no_cycle"], r"ablation\.drop_terms: ablation 'no_cycle' removes the 'cycle' "
                                                     r"term, which supervision 'gt_l2' does not have"),
        (["supervision=triplet", "ablation=no_cycle"], r"ablation\.drop_terms.*'triplet' does not have"),
        (["ablation.drop_terms=[cylce]"], r"ablation\.drop_terms: 'cylce' is not a loss term"),
        (["supervision.terms.cycle=-0.1"], r"supervision\.terms\.cycle=-0\.1"),
        (["supervision.terms.epipolar=null", "ablation=no_cycle"], r"supervision\.terms: .* no loss term left"),
    ],
)
def test_an_ablation_of_an_absent_term_and_bad_terms_fail_validation(overrides, needle):
    with pytest.raises(ValueError, match=needle):
        validate(_compose(overrides))


# float keys that are null by default (each switches a quantity on) and keys typed Any that take a float
OPTIONAL_FLOATS = ["supervision.terms.gt_l2", "supervision.terms.triplet", "supervision.cycle_max_px",
                   "data.max_rotation_deg", "optim.ema_decay", "curriculum.window_frac_start",
                   "trainer.gradient_clip_val", "trainer.val_check_interval", "trainer.limit_train_batches"]


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), float("-inf")])
def test_every_float_hyper_parameter_must_be_finite_naming_the_key(bad):
    """NaN passes every range check that only compares (each comparison is False) and then fails inside training
    with torch's message; every float of the config, at NaN or +-inf, fails validation naming its key."""
    import copy
    import re

    base = _compose(["supervision=pose_gt"])
    flat = OmegaConf.to_container(base, resolve=False)

    def floats(node, prefix=""):
        for k, v in node.items():
            if isinstance(v, dict):
                yield from floats(v, f"{prefix}{k}.")
            elif isinstance(v, float):
                yield f"{prefix}{k}"

    keys = sorted({*floats(flat), *OPTIONAL_FLOATS})
    assert {"optim.lr", "optim.lr_gamma", "supervision.terms.epipolar", "model.matching.temperature"} <= set(keys)
    validate(base)
    for key in keys:
        cfg = copy.deepcopy(base)
        OmegaConf.update(cfg, key, bad)
        with pytest.raises(ValueError, match=rf"{re.escape(key)}={bad}") as e:
            validate(cfg)
        assert str(e.value).count(f"{key}=") == 1, str(e.value)  # named once, not by two checks
    cfg = copy.deepcopy(base)
    cfg.evaluation.thresholds = [1.0, bad, 5.0]
    with pytest.raises(ValueError, match=rf"evaluation\.thresholds\.1={bad} must be a finite number"):
        validate(cfg)


def test_misspelt_term_fails_at_compose_time_naming_it():
    with pytest.raises(ConfigCompositionException) as e:
        _compose(["supervision.terms.cylce=0.1"])
    assert "cylce" in str(e.value) + str(e.value.__cause__)


def test_ablate_sweep_excludes_the_no_op_job():
    """The sweep's jobs as Hydra's sweeper makes them: 4 ablations x 2 supervisions minus gt_l2/no_cycle, and
    every job that is left passes validate()."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from hydra_plugins.capslight_sweeper.filtered_sweeper import FilteredSweeper

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="train", overrides=["experiment=ablate", "paths.output_dir=/tmp/x"],
                      return_hydra_config=True)
    sw = cfg.hydra.sweeper
    assert sw._target_.endswith("FilteredSweeper")
    sweeper = FilteredSweeper(max_batch_size=None, params=dict(sw.params), exclude=list(sw.exclude))
    overrides = OverridesParser.create().parse_overrides([f"{k}={v}" for k, v in sw.params.items()])
    (jobs,) = sweeper.split_arguments(overrides, None)
    combos = {tuple(sorted(j)) for j in jobs}
    assert len(jobs) == len(combos) == 7
    assert ("ablation=no_cycle", "supervision=gt_l2") not in combos
    assert ("ablation=no_cycle", "supervision=pose") in combos
    for job in jobs:
        validate(_compose(["experiment=ablate", *job]))
    # an exclusion that matches nothing is an error, not a silent no-op
    bad = FilteredSweeper(max_batch_size=None, params=dict(sw.params), exclude=[{"supervision": "gt_12"}])
    with pytest.raises(Exception, match="match no job"):
        bad.split_arguments(overrides, None)


def test_paper_experiment():
    cfg = _compose(["experiment=caps_paper"])
    assert cfg.model.backbone.name == "resnet50" and cfg.model.backbone.weights == "imagenet_v1"  # the authors'
    assert cfg.data.batch_size == 6 and cfg.data.num_queries == 500 and cfg.optim.lr == pytest.approx(1e-4)
    assert cfg.trainer.accelerator == "gpu"


def _make_job(target):
    """The config `make <target>` trains: its capslight-train line (`make -n`), composed by the real CLI."""
    import subprocess
    import sys

    from tests.conftest import REPO_ROOT

    dry = subprocess.run(["make", "-n", target, "DATA=/tmp/unused", "ARGS="], cwd=REPO_ROOT, capture_output=True,
                         text=True, check=True).stdout
    (line,) = [ln for ln in dry.splitlines() if "capslight-train" in ln]
    args = line.split("capslight-train", 1)[1].split()
    job = subprocess.run([sys.executable, "-m", "capslight.training.train", *args, "--cfg", "job"], cwd=REPO_ROOT,
                         capture_output=True, text=True)
    assert job.returncode == 0, job.stderr[-2000:]
    return args, OmegaConf.create(job.stdout)


def test_make_train_and_train_long_are_one_recipe_at_two_lengths():
    """`make train` runs experiment=cpu_default and `make train-long` experiment=train_long: the same model, data,
    optimiser and supervision (the CPU default plus the winning training levers, stride-8 coarse features and an
    EMA of the weights), the long one with more steps and a longer time budget; the levers measured worse stay
    off. Two differences. The instance-normalised input wins at make train's length and not from step 0 at
    train-long's (docs/results/train-long.md), so train-long reads the paper's and switches to the
    instance input for its last 800 steps. Both train at the softmax temperature 0.05, which won at both lengths
    against the schema's 0.1 (docs/results/temperature.md). And make train describes with the test-time pyramid
    [1, 2], train-long (whose checkpoint ships for real photos) with the one pass (docs/results/fp32.md). And make
    train buys steps in fp32 with a one-block layer3 and progressive resizing from 144x192, which train-long (whose
    checkpoint ships) does not use, and make train's Adam lr is 2e-4 (train-long: the paper's 1e-4)."""
    args, short = _make_job("train")
    assert "experiment=cpu_default" in args
    args, long = _make_job("train-long")
    assert "experiment=train_long" in args
    assert short.experiment_name == "cpu_default" and long.experiment_name == "train_long"
    assert (short.model.input_norm, long.model.input_norm) == ("instance", "imagenet")
    assert (long.curriculum.input_norm_to, long.curriculum.input_norm_switch_step) == ("instance", 3600)
    assert short.curriculum.input_norm_to is None
    assert (short.model.backbone.layer3_blocks, long.model.backbone.layer3_blocks) == (1, None)
    assert list(short.curriculum.image_size_start) == [144, 192] and long.curriculum.image_size_start is None
    assert short.curriculum.image_size_switch_step / short.trainer.max_steps == pytest.approx(0.63)
    assert (short.evaluation.checkpoint, long.evaluation.checkpoint) == ("last", "last")
    # and the softmax temperature: 0.05 for both, against the schema's 0.1 (the paper's recipe keeps the schema's)
    assert short.model.matching.temperature == long.model.matching.temperature == 0.05
    assert _compose([]).model.matching.temperature == 0.1
    assert (list(short.model.descriptor_scales), list(long.model.descriptor_scales)) == ([1.0, 2.0], [1.0])
    # make train's Adam lr is twice the paper's (its fp32 budget stops at 1300-1700 steps); train-long keeps 1e-4
    assert (short.optim.lr, long.optim.lr) == (pytest.approx(2e-4), pytest.approx(1e-4))
    long.optim.lr = short.optim.lr
    long.model.input_norm = short.model.input_norm
    long.model.descriptor_scales = short.model.descriptor_scales
    long.curriculum.input_norm_to, long.curriculum.input_norm_switch_step = None, 0
    long.model.backbone.layer3_blocks = short.model.backbone.layer3_blocks
    long.curriculum.image_size_start = short.curriculum.image_size_start
    long.curriculum.image_size_switch_step = short.curriculum.image_size_switch_step
    for key in ("model", "optim", "curriculum", "supervision", "ablation"):
        assert long[key] == short[key], key
    # make train's batch of 2 at 192x256 (it won per second of CPU on short runs, and in the long runs against the
    # batch-4 recipe at 240x320 that train-long was before) for both
    assert long.data == short.data
    assert short.data.batch_size == 2 and list(short.data.image_size) == [192, 256]
    assert long.trainer.max_steps > short.trainer.max_steps and long.evaluation.curve_every_n_steps > 0
    assert short.model.coarse_stride == 8
    # time budgets (trainer.max_time): make train's 20 min in all, train-long's 75 min of training
    assert max_time_seconds(short.trainer.max_time) == 870 and max_time_seconds(long.trainer.max_time) == 4500
    default = _compose([])  # the schema's defaults: stride 16 (the paper's), so every other experiment keeps it
    assert default.model.coarse_stride == 16 and default.optim.ema_decay is None  # the EMA is off by default
    assert list(default.data.image_size) == [240, 320]
    # the test-time descriptor: make train leans on the fine level, the schema keeps the paper's equal halves
    assert short.model.descriptor_coarse_weight == 0.75 and default.model.descriptor_coarse_weight == 1.0
    assert short.optim.ema_decay == 0.99 and default.optim.lr == pytest.approx(1e-4)  # the schema keeps the paper's lr
    assert {k: v for k, v in short.optim.items() if k not in ("ema_decay", "lr")} == {
        k: v for k, v in default.optim.items() if k not in ("ema_decay", "lr")}
    assert {k: v for k, v in short.curriculum.items() if not k.startswith("image_size")} == {
        k: v for k, v in default.curriculum.items() if not k.startswith("image_size")}
    assert default.curriculum.image_size_start is None and default.model.backbone.layer3_blocks is None
    validate(_compose(["experiment=train_long"]))
    validate(_compose(["experiment=cpu_default"]))


@pytest.mark.parametrize(
    "override, needle",
    [
        ("model.backbone.nmae=resnet18", "nmae"),
        ("supervision.w_cycle=0.2", "w_cycle"),
        ("data.batch_size=four", "batch_size"),
        ("supervision=pos", "pos"),
    ],
)
def test_misspelt_override_fails_naming_it(override, needle):
    with pytest.raises(ConfigCompositionException) as e:
        _compose([override])
    assert needle in str(e.value) + str(e.value.__cause__)


@pytest.mark.parametrize(
    "override, needle",
    [
        ("model.backbone.name=resnet99", "model.backbone.name"),
        ("optim.lr=-1e-4", "optim.lr"),
        ("model.matching.window_frac=1.5", "window_frac"),
        ("model.descriptor_coarse_weight=0", r"descriptor_coarse_weight=0.0 must be a finite number > 0 \(levels="),
        ("model.descriptor_scales=[1,1]", "model.descriptor_scales=[1.0, 1.0] must be a non-empty list of distinct"),
        ("model.descriptor_scales=[]", "model.descriptor_scales=[] must be a non-empty list"),
        ("model.coarse_stride=4", r"model.coarse_stride=4 is not one of 16\|8"),  # the backbone's COARSE_STRIDES
        ("data.image_size=[250,320]", "data.image_size"),
        ("data.image_size=[64]", r"data.image_size=[64] must be [H, W]"),
        ("data.color_jitter.hue=2", r"data.color_jitter.hue=2.0 must be in [0, 0.5]"),
        ("data.color_jitter.brightness=-1", "data.color_jitter.brightness"),
        ("trainer.val_check_interval=0", r"trainer.val_check_interval=0 must be"),
        ("trainer.val_check_interval=1.5", "trainer.val_check_interval=1.5"),
        ("trainer.accumulate_grad_batches=0", r"trainer.accumulate_grad_batches=0 must be >= 1"),
        ("trainer.log_every_n_steps=0", "trainer.log_every_n_steps"),
        ("trainer.max_steps=0", "trainer.max_steps"),
        ("data.extra_train_shards=['x/*.h5','']", "data.extra_train_shards=['x/*.h5', ''] has an empty entry"),
    ],
)
def test_bad_values_fail_validation(override, needle):
    import re

    with pytest.raises(ValueError, match=re.escape(needle) if "[" in needle else needle.replace(".", r"\.")):
        validate(_compose([override]))


def test_cluster_launcher_composes():
    """`hydra/launcher=submitit_slurm` (hydra-submitit-launcher) is installed and composes with our hydra config."""
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="train", overrides=["hydra/launcher=submitit_slurm", "paths.output_dir=/tmp/x"],
                      return_hydra_config=True)
    assert cfg.hydra.launcher._target_.endswith("SlurmLauncher")
    subdir = OmegaConf.to_container(cfg.hydra.sweep, resolve=False)["subdir"]
    assert subdir == "${hydra.job.num}_${supervision.name}_${ablation.name}_s${seed}"


@pytest.mark.parametrize("args, needle", [
    (["CKPT=/nonexistent/last.ckpt"], "CKPT=/nonexistent/last.ckpt is not a file"),
    (["CKPT=pyproject.toml", "REAL=/nonexistent"], "/nonexistent/homography"),
    (["REAL=/nonexistent"], "/nonexistent/sfm/sacre_coeur"),  # no CKPT: the shipped weights, the data checked
    (["STEER=1", "FRAMES=1"], "STEER=1 and FRAMES=1 do not combine"),
])
def test_make_eval_real_names_what_is_missing(args, needle):
    """`make eval-real` stops before any evaluation, naming the missing checkpoint or data folder."""
    import subprocess

    from tests.conftest import REPO_ROOT

    stamp = REPO_ROOT / ".venv" / ".installed"
    if not stamp.is_file() or stamp.stat().st_mtime < (REPO_ROOT / "pyproject.toml").stat().st_mtime:
        pytest.skip("needs an up-to-date .venv (make setup): the target depends on it and would install first")
    run = subprocess.run(["make", "--no-print-directory", "eval-real", *args], cwd=REPO_ROOT, capture_output=True,
                         text=True)
    assert run.returncode != 0 and needle in run.stdout + run.stderr, run.stdout + run.stderr
