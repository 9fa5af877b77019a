"""The switches toward the authors' implementation (fidelity sweep) from one list, capslight.config.REFERENCE_SWITCHES:
experiment=caps_paper sets every one, +research/fidelity=<item> exactly one item, research=fidelity sweeps them all,
and docs/reference-differences.md documents each key. A new switch added to the list and forgotten anywhere fails."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from capslight.config import CAPSLIGHT_VALUES, DEFAULT_IS_REFERENCE, REFERENCE_SWITCHES, register_configs, validate
from tests.conftest import CONF_DIR, REPO_ROOT, flat_config

register_configs()
KEYS = {k: v for item in REFERENCE_SWITCHES.values() for k, v in item.items()}
NOW_DEFAULT = {k for item in DEFAULT_IS_REFERENCE for k in REFERENCE_SWITCHES[item]}


def _compose(overrides, with_hydra=False):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="train", overrides=["paths.output_dir=/tmp/capslight-test", *overrides],
                       return_hydra_config=with_hydra)



def test_caps_paper_sets_every_switch_to_the_reference():
    cfg = _compose(["experiment=caps_paper"])
    validate(cfg)
    default = _compose([])
    for key, ref in KEYS.items():
        assert OmegaConf.select(cfg, key) == ref, key
        if key in NOW_DEFAULT:  # the sweep's winners are the default
            assert OmegaConf.select(default, key) == ref, f"{key}: DEFAULT_IS_REFERENCE names it, the default differs"
        else:
            assert OmegaConf.select(default, key) != ref, f"{key}: the default is already the reference value"
    # the reference masks' fine threshold follows the window (the authors use their window_size)
    assert cfg.supervision.fine_mask_frac == cfg.model.matching.window_frac == 0.125
    assert cfg.model.matching.window_center == "argmax" and cfg.supervision.terms.cycle == 0.1


@pytest.mark.parametrize("item", sorted(REFERENCE_SWITCHES))
def test_each_fidelity_item_flips_exactly_its_switches(item):
    # from the sweep's baseline (the CPU default it was measured from), each item is a real change
    base = flat_config(_compose(["research=fidelity"]))
    got = flat_config(_compose(["research=fidelity", f"research/fidelity={item}"]))
    changed = {k for k in got if got[k] != base.get(k)}
    # loss_masks also ties supervision.fine_mask_frac to the window fraction (0.125 either way by default)
    assert changed - {"supervision.fine_mask_frac"} == set(REFERENCE_SWITCHES[item]), item
    for k, v in REFERENCE_SWITCHES[item].items():
        assert got[k] == v, k


def test_fidelity_all_is_every_item_and_the_sweep_lists_each_once():
    base = flat_config(_compose(["research=fidelity"]))
    every = flat_config(_compose(["research=fidelity", "research/fidelity=all"]))
    assert {k for k in every if every[k] != base.get(k)} == set(KEYS)
    files = sorted(p.stem for p in (CONF_DIR / "research" / "fidelity").glob("*.yaml"))
    assert files == sorted([*REFERENCE_SWITCHES, "all", "none"])
    cfg = _compose(["research=fidelity"], with_hydra=True)
    jobs = cfg.hydra.sweeper.params["research/fidelity"].split(",")
    assert sorted(jobs) == sorted([*REFERENCE_SWITCHES, "all", "none"]) and len(set(jobs)) == len(jobs)
    assert cfg.trainer.max_steps == 500
    for job in jobs:  # every job of the sweep composes and validates
        got = _compose(["research=fidelity", f"research/fidelity={job}"])
        validate(got)
        for k, v in (REFERENCE_SWITCHES.get(job, {}) if job != "all" else KEYS).items():
            assert OmegaConf.select(got, k) == v, (job, k)


def test_the_doc_names_every_switch():
    doc = (REPO_ROOT / "docs" / "reference-differences.md").read_text()
    missing = [k for k in KEYS if f"`{k}`" not in doc]
    assert not missing, f"docs/reference-differences.md does not document {missing}"


def test_the_sweep_baseline_is_the_default_with_capslight_values_on_the_winners():
    """research=fidelity's and research=levers' baseline (conf/research/baseline/capslight_values.yaml) differs from
    the default exactly on the switches that the sweep made the default (and on the run length), so their committed
    tables stay reproducible."""
    assert set(CAPSLIGHT_VALUES) == NOW_DEFAULT
    default = flat_config(_compose([]))
    for exp in ("fidelity", "levers"):
        base = flat_config(_compose([f"research={exp}"]))
        changed = {k for k in base if base[k] != default.get(k)}
        assert changed - {"experiment_name", "trainer.max_steps", "trainer.val_check_interval"} == NOW_DEFAULT, exp
        for k, v in CAPSLIGHT_VALUES.items():
            assert base[k] == v and default[k] != v, (exp, k)


def test_the_plain_modules_default_to_the_schema_on_the_winners():
    """A user who builds the modules by hand (``CAPSNet()``, ``CAPSLoss()``, ``PosePairDataset(...)``) or from a
    partial config gets what a run's strict config gives on the four switches the sweep made the default, not the
    values it replaced."""
    import inspect

    from capslight.data.dataset import PosePairDataset
    from capslight.losses import CAPSLoss
    from capslight.models import CAPSNet

    schema = flat_config(_compose([]))
    net, partial = CAPSNet(), CAPSNet.from_config({})
    pruning = inspect.signature(PosePairDataset).parameters["query_pruning"].default
    built = {"model.matching.cycle": (net.cycle, partial.cycle),
             "model.pair_batchnorm": (net.pair_batchnorm, partial.pair_batchnorm),
             "supervision.weight_norm": (CAPSLoss().switches.weight_norm,
                                         CAPSLoss.from_config({}).switches.weight_norm),
             "data.query_pruning": (pruning, pruning)}
    assert set(built) == set(CAPSLIGHT_VALUES)
    for key, values in built.items():
        assert values == (schema[key], schema[key]) and schema[key] != CAPSLIGHT_VALUES[key], key


def test_caps_paper_sets_the_later_differences_and_the_sweep_does_not():
    """PAPER_SWITCHES (the later differences: the pixel convention, one-pass variance, V1 weights, NCHW, fp32,
    norm guards): set by experiment=caps_paper, capslight's value by default, and left out of research/fidelity=all and
    the sweep's jobs, whose measured table stays reproducible."""
    from capslight.config import PAPER_SWITCHES

    paper = flat_config(_compose(["experiment=caps_paper"]))
    default = flat_config(_compose([]))
    every = flat_config(_compose(["research=fidelity", "research/fidelity=all"]))
    base = flat_config(_compose(["research=fidelity"]))
    assert not set(PAPER_SWITCHES) & set(KEYS)
    for key, ref in PAPER_SWITCHES.items():
        assert paper[key] == ref, key
        assert default[key] != ref and every[key] == base[key] != ref, key
    doc = (REPO_ROOT / "docs" / "reference-differences.md").read_text()
    assert not [k for k in PAPER_SWITCHES if f"`{k}`" not in doc]
