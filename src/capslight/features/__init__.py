"""Inference: the public :class:`CAPS` API, feature methods (CAPS and classical baselines behind one interface,
with a registry), mutual-NN matching and the hloc export.

``from capslight.features import CAPS, match_pair, build_method``. Submodules are imported lazily so that the
classical parts do not pull in the network.
"""

from __future__ import annotations

import importlib

_LAZY = {
    "CAPS": "capslight.features.caps",
    "match_pair": "capslight.features.caps",
    "load_checkpoint_net": "capslight.features.caps",
    "mutual_nn_match": "capslight.features.nearest_neighbours",
    "Matches": "capslight.features.nearest_neighbours",
    "build_method": "capslight.features.methods",
    "method_names": "capslight.features.methods",
    "register_method": "capslight.features.methods",
    "FeatureMethod": "capslight.features.methods",
    "Method": "capslight.features.methods",
}

__all__ = list(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'capslight.features' has no attribute {name!r}")
