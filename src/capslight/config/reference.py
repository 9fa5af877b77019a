"""The switches toward the authors' implementation, as config keys and values (docs/reference-differences.md).

Each item of the table in docs/reference-differences.md that a switch controls maps to its keys' reference values.
``experiment=caps_paper`` sets them all, ``conf/research/fidelity/<item>.yaml`` one item (the fidelity sweep,
``research=fidelity``: docs/results/fidelity.md), and tests/config/test_fidelity.py checks the three and the doc against
these lists. Plain data: no Hydra, no OmegaConf.
"""

from __future__ import annotations

from typing import Any

__all__ = ["REFERENCE_SWITCHES", "DEFAULT_IS_REFERENCE", "CAPSLIGHT_VALUES", "PAPER_SWITCHES"]

# The fidelity sweep's items: the item -> {config key: the authors' value}; the number is the item's row in the
# table of docs/reference-differences.md. Item 2 (the pixel convention) is in PAPER_SWITCHES; item 12 needs no switch.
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

# The items whose authors' value is the schema's default: in the fidelity sweep (docs/results/fidelity.md) each was
# no worse alone and the four together better than capslight's values, over three seeds each.
DEFAULT_IS_REFERENCE: tuple[str, ...] = ("cycle_path", "weight_norm", "pair_batchnorm", "query_pruning")

# capslight's values of DEFAULT_IS_REFERENCE's keys: the research sweeps' baseline
# (conf/research/baseline/capslight_values.yaml, under research=fidelity and research=levers) sets them, so that the
# sweeps' recorded tables reproduce from their configs.
CAPSLIGHT_VALUES: dict[str, Any] = {
    "model.matching.cycle": "capslight",
    "supervision.weight_norm": "pair",
    "model.pair_batchnorm": "joint",
    "data.query_pruning": "exact",
}

# The differences outside the fidelity sweep ("the later differences" of docs/reference-differences.md): the key
# -> the authors' value. experiment=caps_paper sets each of them itself; conf/research/fidelity/all.yaml and the
# sweep (research=fidelity) do not, so that the sweep's recorded table reproduces. The defaults are capslight's.
PAPER_SWITCHES: dict[str, Any] = {
    "model.pixel_convention": "reference",  # item 2 of docs/reference-differences.md
    "model.matching.variance": "one_pass",
    "model.backbone.weights": "imagenet_v1",
    "model.channels_last": False,  # the authors' NCHW: their convolutions' summation order, and faster in fp32 on a CPU
    "trainer.precision": "32-true",
    "supervision.norm_guard": "reference",
}
