"""capslight: CAPS descriptors learned from camera poses alone (Wang et al., ECCV 2020).

Public API (imported lazily so that ``import capslight`` stays cheap)::

    from capslight import CAPS, match_pair
    caps = CAPS.from_checkpoint("best.ckpt")
    feats = caps.extract(image, keypoints="sift")
"""

from __future__ import annotations

__version__ = "0.1.0"

_LAZY = {
    "CAPS": ("capslight.features.caps", "CAPS"),
    "match_pair": ("capslight.features.caps", "match_pair"),
    "mutual_nn_match": ("capslight.features.nearest_neighbours", "mutual_nn_match"),
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        mod, attr = _LAZY[name]
        return getattr(importlib.import_module(mod), attr)
    raise AttributeError(f"module 'capslight' has no attribute {name!r}")


__all__ = ["CAPS", "match_pair", "mutual_nn_match", "__version__"]
