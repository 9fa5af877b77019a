"""Every config group composes with every value into the typed schema; misspelt or mistyped keys fail loudly."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

from capslight.config import ABLATIONS, SUPERVISIONS, TrainConfig, register_configs, validate
from tests.conftest import CONF_DIR

register_configs()


def _compose(overrides: list[str]):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="train", overrides=["paths.output_dir=/tmp/capslight-test", *overrides])


def _group_values(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))


GROUPS = ["model", "model/backbone", "supervision", "ablation", "data", "trainer", "logger", "callbacks", "paths",
          "experiment", "debug"]


def test_every_group_exists():
    for g in GROUPS + ["hydra"]:
        assert (CONF_DIR / g).is_dir(), g
        assert _group_values(g), f"group {g} has no values"


@pytest.mark.parametrize("group", GROUPS)
def test_every_value_of_every_group_composes(group):
    for value in _group_values(group):
        cfg = _compose([f"{group}={value}"])
        assert OmegaConf.get_type(cfg) is TrainConfig
        validate(cfg)


def test_config_values_reach_the_schema():
    cfg = _compose(["supervision=gt_l2", "ablation=no_c2f", "model/backbone=resnet50"])
    assert cfg.supervision.name == "gt_l2" and cfg.supervision.w_gt == 1.0 and cfg.supervision.w_epipolar == 0.0
    assert cfg.ablation.name == "no_c2f" and cfg.model.coarse_to_fine is False
    assert cfg.model.backbone.name == "resnet50"
    cfg = _compose(["ablation=no_cycle"])
    assert cfg.supervision.w_cycle == 0.0 and cfg.supervision.w_epipolar == 1.0
    cfg = _compose(["supervision=gt_l2", "ablation=no_reweight"])
    assert cfg.supervision.reweight is False and cfg.supervision.name == "gt_l2"


def test_lists_match_config_files():
    assert set(_group_values("supervision")) == set(SUPERVISIONS)
    assert set(_group_values("ablation")) == set(ABLATIONS)


def test_paper_experiment():
    cfg = _compose(["experiment=caps_paper"])
    assert cfg.model.backbone.name == "resnet50" and cfg.model.backbone.weights == "imagenet"
    assert cfg.data.batch_size == 6 and cfg.data.num_queries == 500 and cfg.optim.lr == pytest.approx(1e-4)
    assert cfg.trainer.accelerator == "gpu"


@pytest.mark.parametrize(
    "override, needle",
    [
        ("model.backbone.nmae=resnet18", "nmae"),
        ("supervision.w_cylce=0.2", "w_cylce"),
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
        ("data.image_size=[250,320]", "data.image_size"),
        ("supervision.name=unknown", "supervision.name"),
    ],
)
def test_bad_values_fail_validation(override, needle):
    with pytest.raises(ValueError, match=needle.replace(".", r"\.")):
        validate(_compose([override]))


def test_cluster_launcher_composes():
    """`hydra/launcher=submitit_slurm` (hydra-submitit-launcher) is installed and composes with our hydra config."""
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="train", overrides=["hydra/launcher=submitit_slurm", "paths.output_dir=/tmp/x"],
                      return_hydra_config=True)
    assert cfg.hydra.launcher._target_.endswith("SlurmLauncher")
    subdir = OmegaConf.to_container(cfg.hydra.sweep, resolve=False)["subdir"]
    assert subdir == "${hydra.job.num}_${supervision.name}_${ablation.name}_s${seed}"
