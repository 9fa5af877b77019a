"""The switches toward the authors' implementation (issue 9) from one list, capslight.config.REFERENCE_SWITCHES:
experiment=caps_paper sets every one, +fidelity=<item> exactly one item, experiment=fidelity sweeps them all, and
docs/reference-differences.md documents each key. A new switch added to the list and forgotten anywhere fails."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from capslight.config import REFERENCE_SWITCHES, register_configs, validate
from tests.conftest import CONF_DIR, REPO_ROOT, flat_config

register_configs()
KEYS = {k: v for item in REFERENCE_SWITCHES.values() for k, v in item.items()}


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
        assert OmegaConf.select(default, key) != ref, f"{key}: the default is already the reference value"
    # the reference masks' fine threshold follows the window (the authors use their window_size)
    assert cfg.supervision.fine_mask_frac == cfg.model.matching.window_frac == 0.125
    assert cfg.model.matching.window_center == "argmax" and cfg.supervision.terms.cycle == 0.1


@pytest.mark.parametrize("item", sorted(REFERENCE_SWITCHES))
def test_each_fidelity_item_flips_exactly_its_switches(item):
    base = flat_config(_compose([]))
    got = flat_config(_compose([f"+fidelity={item}"]))
    changed = {k for k in got if got[k] != base.get(k)}
    # loss_masks also ties supervision.fine_mask_frac to the window fraction (0.125 either way by default)
    assert changed - {"supervision.fine_mask_frac"} == set(REFERENCE_SWITCHES[item]), item
    for k, v in REFERENCE_SWITCHES[item].items():
        assert got[k] == v, k


def test_fidelity_all_is_every_item_and_the_sweep_lists_each_once():
    base, every = flat_config(_compose([])), flat_config(_compose(["+fidelity=all"]))
    assert {k for k in every if every[k] != base.get(k)} == set(KEYS)
    assert sorted(p.stem for p in (CONF_DIR / "fidelity").glob("*.yaml")) == sorted([*REFERENCE_SWITCHES, "all",
                                                                                     "none"])
    cfg = _compose(["experiment=fidelity"], with_hydra=True)
    jobs = cfg.hydra.sweeper.params["fidelity"].split(",")
    assert sorted(jobs) == sorted([*REFERENCE_SWITCHES, "all", "none"]) and len(set(jobs)) == len(jobs)
    assert cfg.trainer.max_steps == 500
    for job in jobs:  # every job of the sweep composes and validates
        got = _compose(["experiment=fidelity", f"fidelity={job}"])
        validate(got)
        for k, v in (REFERENCE_SWITCHES.get(job, {}) if job != "all" else KEYS).items():
            assert OmegaConf.select(got, k) == v, (job, k)


def test_the_doc_names_every_switch():
    doc = (REPO_ROOT / "docs" / "reference-differences.md").read_text()
    missing = [k for k in KEYS if f"`{k}`" not in doc]
    assert not missing, f"docs/reference-differences.md does not document {missing}"
