"""Matchers, a config group (``conf/matcher/``): ``mnn`` (mutual nearest neighbours, the paper's protocols),
``ratio`` (Lowe's ratio test, mutual by default) and ``lightglue`` (kornia's LightGlue with the weights of the
``peers`` extra, for DISK and ALIKED features).

A matcher is a callable ``matcher(feats0, feats1) -> Matches`` on two feature dicts as every capslight method
returns them (``keypoints (N, 2)`` px, ``descriptors (N, D)``, ``image_hw (2,)``), with ``config()`` (a JSON-able
dict for cache keys). Each matcher has its own typed config dataclass (``MATCHERS`` maps the group's option names
to them); :func:`build_matcher` builds one from such a config.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

import numpy as np

from capslight.features.frames import FRAME_DESCRIPTORS, match_best_frame
from capslight.features.matching import Matches, mutual_nn_match

__all__ = [
    "Matcher",
    "ScoredMatches",
    "MNNMatcherConfig",
    "RatioMatcherConfig",
    "LightGlueMatcherConfig",
    "NNMatcher",
    "LightGlueMatcher",
    "MATCHERS",
    "build_matcher",
    "match_features",
    "register_matcher_configs",
]


class Matcher(Protocol):
    name: str

    def __call__(self, feats0: dict, feats1: dict) -> Matches: ...

    def config(self) -> dict[str, Any]: ...


@dataclass
class ScoredMatches(Matches):
    """Matches of a learned matcher: ``confidence (M,)`` in (0, 1] is the matcher's own score (``scores()`` returns
    it); ``distances`` are ``1 - confidence`` (a dissimilarity, to sort by like descriptor distances) and
    ``ratios`` are 1 (there is no nearest-neighbour ratio)."""

    confidence: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))

    def scores(self) -> np.ndarray:
        return self.confidence.astype(np.float32)


@dataclass
class MNNMatcherConfig:
    """Mutual NN; in ``capslight-eval`` its ratio test and distance cap are ``method.ratio`` and
    ``method.max_distance`` (off in the paper's protocols), so this config has no fields of its own."""

    name: str = "mnn"


@dataclass
class RatioMatcherConfig:
    name: str = "ratio"
    ratio: float = 0.8  # Lowe's ratio d1 / d2 < ratio
    mutual: bool = True  # and mutual NN on top (what method.ratio did before the matcher group)
    max_distance: float | None = None


@dataclass
class LightGlueMatcherConfig:
    name: str = "lightglue"
    features: str | None = None  # disk | aliked; null: the method's own (DISK or ALIKED)
    weights: str | None = None  # null: the file shipped by the peers extra
    filter_threshold: float = 0.1  # LightGlue's match confidence threshold
    depth_confidence: float = 0.95  # early stopping (-1: off)
    width_confidence: float = 0.99  # point pruning (-1: off)


@dataclass
class NNMatcher:
    """Nearest-neighbour matching of the descriptors (L2, or Hamming for packed binary ones)."""

    name: str = "mnn"
    mutual: bool = True
    ratio: float | None = None
    max_distance: float | None = None

    def __post_init__(self):
        if self.ratio is not None and not 0 < self.ratio <= 1:
            raise ValueError(f"matcher.ratio={self.ratio} must be in (0, 1]")

    def __call__(self, feats0: dict, feats1: dict) -> Matches:
        # at the test-time frame search's best frame when the features have frames, else as they are
        return match_best_frame(feats0["descriptors"], feats1["descriptors"], self._match,
                                feats0.get(FRAME_DESCRIPTORS), feats1.get(FRAME_DESCRIPTORS))[0]

    def _match(self, desc0, desc1) -> Matches:
        return mutual_nn_match(desc0, desc1, mutual=self.mutual, ratio=self.ratio, max_distance=self.max_distance)

    def config(self) -> dict[str, Any]:
        return asdict(self)


class LightGlueMatcher:
    """kornia's LightGlue for ``features`` (``disk`` or ``aliked``) with the shipped weights."""

    def __init__(self, features: str, weights: str | None = None, filter_threshold: float = 0.1,
                 depth_confidence: float = 0.95, width_confidence: float = 0.99, name: str = "lightglue"):
        from capslight.features.learned import LIGHTGLUE_WEIGHTS

        if features not in LIGHTGLUE_WEIGHTS:
            raise ValueError(f"matcher.features={features!r}: LightGlue has weights for {tuple(LIGHTGLUE_WEIGHTS)}")
        if not 0 <= filter_threshold < 1:
            raise ValueError(f"matcher.filter_threshold={filter_threshold} must be in [0, 1)")
        self.name = name
        self.features = features
        self.weights = weights
        self.conf = {"filter_threshold": float(filter_threshold), "depth_confidence": float(depth_confidence),
                     "width_confidence": float(width_confidence)}

    @property
    def net(self):
        # loaded on first use (so configs validate without reading 45 MB), once per setting
        from capslight.features.learned import cached_lightglue

        return cached_lightglue(self.features, self.weights, tuple(sorted(self.conf.items())))

    def __call__(self, feats0: dict, feats1: dict) -> Matches:
        from capslight.features.learned import lightglue_match

        for i, f in enumerate((feats0, feats1)):
            if FRAME_DESCRIPTORS in f:
                raise ValueError(f"LightGlue cannot match over the frame search's frames (image {i}); use matcher=mnn")
            d = np.asarray(f["descriptors"])
            if d.dtype == np.uint8:
                raise ValueError(f"LightGlue ({self.features}) cannot match binary descriptors (image {i})")
        idx, conf = lightglue_match(self.net, feats0, feats1)
        return ScoredMatches(idx, (1.0 - conf).astype(np.float32), np.ones(len(conf), np.float32), conf)

    def config(self) -> dict[str, Any]:
        from capslight.features.learned import LIGHTGLUE_WEIGHTS
        from capslight.keypoints.learned import weights_identity

        return {"name": self.name, "features": self.features, **self.conf,
                "weights": weights_identity(self.weights, LIGHTGLUE_WEIGHTS[self.features])}


MATCHERS: dict[str, type] = {
    "mnn": MNNMatcherConfig,
    "ratio": RatioMatcherConfig,
    "lightglue": LightGlueMatcherConfig,
}


def build_matcher(cfg, method=None) -> Matcher:
    """A matcher from its config (a dataclass above, a DictConfig or a dict with ``name``); ``method``: the feature
    method it will match, which picks LightGlue's weights when ``features`` is null."""
    get = cfg.get if hasattr(cfg, "get") else lambda k, d=None: getattr(cfg, k, d)
    name = get("name")
    if name not in MATCHERS:
        raise ValueError(f"matcher.name={name!r} is not one of {tuple(MATCHERS)}")
    if name in ("mnn", "ratio"):
        return NNMatcher(name=name, mutual=bool(get("mutual", True)), ratio=get("ratio"),
                         max_distance=get("max_distance"))
    features = get("features") or getattr(method, "lightglue", None)
    if features is None:
        raise ValueError(
            f"matcher=lightglue needs matcher.features=disk|aliked: method "
            f"{getattr(method, 'name', None)!r} has no LightGlue weights (LightGlue matches DISK and ALIKED features)"
        )
    # LightGlue's weights are trained on one detector's keypoints with its own descriptors: refuse other pairings
    if method is not None and getattr(method, "lightglue", None) != features:
        raise ValueError(f"matcher.features={features!r} does not fit method {getattr(method, 'name', method)!r} "
                         f"(LightGlue matches the disk and aliked methods with their own weights)")
    return LightGlueMatcher(features, weights=get("weights"), filter_threshold=get("filter_threshold", 0.1),
                            depth_confidence=get("depth_confidence", 0.95),
                            width_confidence=get("width_confidence", 0.99))


def match_features(feats0: dict, feats1: dict, match: dict | None = None, method=None) -> Matches:
    """Match two feature dicts with the matcher that ``match`` describes: a matcher config with ``name`` (a JSON-able
    dict, so it can key a prediction cache), or, without ``name``, :func:`mutual_nn_match`'s keywords (``ratio``,
    ``max_distance``, ``mutual``: the mutual-NN matcher). ``method``: the method that made the features (it picks
    LightGlue's weights)."""
    match = dict(match or {})
    if "name" not in match:
        match = {"name": "mnn", **match}
    return build_matcher(match, method)(feats0, feats1)


def register_matcher_configs(group: str = "matcher") -> None:
    """Store each matcher's schema in Hydra's ConfigStore as ``<group>/<name>_schema`` (the YAML files of the group
    list it first in their defaults, so a misspelt key fails at compose time)."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    for name, node in MATCHERS.items():
        cs.store(group=group, name=f"{name}_schema", node=node)
