"""The mild photometric jitter preset (``+data/color_jitter=mild``, lever jitter_mild): composes into the typed
schema, turns the jitter on, and changes images less than the paper's jitter (the schema default)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hydra import compose, initialize_config_dir

from capslight.config import register_configs, validate
from capslight.data.transforms import color_jitter

CONF = Path(__file__).resolve().parents[2] / "conf"


def _compose(overrides):
    register_configs()
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        return compose("train", overrides=overrides)


def test_mild_preset_composes_and_is_milder_than_the_papers():
    base, mild = _compose([]), _compose(["+data/color_jitter=mild"])
    validate(mild)
    assert not base.data.augment and mild.data.augment  # the embedded default stays without jitter
    assert mild.data.root == base.data.root and mild.data.image_size == base.data.image_size
    for k in ("brightness", "contrast", "saturation", "hue"):
        assert 0 < mild.data.color_jitter[k] < base.data.color_jitter[k], k
    img = np.random.default_rng(0).uniform(0.1, 0.9, (32, 32, 3)).astype(np.float32)
    change = {}
    for name, cj in (("paper", base.data.color_jitter), ("mild", mild.data.color_jitter)):
        kw = {k: float(cj[k]) for k in ("brightness", "contrast", "saturation", "hue")}
        change[name] = np.mean([np.abs(color_jitter(img, np.random.default_rng(s), **kw) - img).mean()
                                for s in range(64)])
    assert change["mild"] < 0.5 * change["paper"], change
