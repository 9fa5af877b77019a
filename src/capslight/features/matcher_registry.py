"""Matchers, a config group (``conf/matcher/``): ``mnn`` (mutual nearest neighbours, the paper's protocols),
``ratio`` (Lowe's ratio test, mutual by default), ``lightglue`` (kornia's LightGlue with the weights of the
``peers`` extra, for DISK and ALIKED features) and ``caps_soft`` (CAPS's own coarse-to-fine soft matching with
its uncertainty, for method caps: :mod:`capslight.features.soft_matching`).

A matcher is a callable ``matcher(feats0, feats1) -> Matches`` on two feature dicts as every capslight method
returns them (``keypoints (N, 2)`` px, ``descriptors (N, D)``, ``image_hw (2,)``), with ``config()`` (a JSON-able
dict for cache keys). A matcher with ``needs_images = True`` (``caps_soft``) also takes the two images,
``matcher(feats0, feats1, images=(image0, image1))``, and returns :class:`PointMatches` (keypoints of image 0 to
predicted points of image 1) instead. Each matcher has its own typed config dataclass (``MATCHERS`` maps the
group's option names to them); :func:`build_matcher` builds one from such a config. :func:`pair_match_array` and
:func:`match_points` are what the benchmarks use: one cacheable array per pair and the matched points from it,
whatever the matcher.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

import numpy as np

from capslight.features.frames import FRAME_DESCRIPTORS, match_best_frame
from capslight.features.nearest_neighbours import Matches, PointMatches, mutual_nn_match

__all__ = [
    "Matcher",
    "ScoredMatches",
    "MNNMatcherConfig",
    "RatioMatcherConfig",
    "LightGlueMatcherConfig",
    "CapsSoftMatcherConfig",
    "NNMatcher",
    "LightGlueMatcher",
    "CapsSoftMatcher",
    "pair_match_array",
    "match_points",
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
    mutual: bool = True  # and mutual NN on top (as method.ratio under matcher=mnn)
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
class CapsSoftMatcherConfig:
    """CAPS's coarse-to-fine soft matches of image 0's keypoints anywhere in image 1, with sigma (method caps only;
    :mod:`capslight.features.soft_matching`). Pixels of the given images; null: that filter off."""

    name: str = "caps_soft"
    sigma_max: float | None = None  # keep sigma <= sigma_max (px)
    top_k: int | None = None  # then the top_k lowest sigmas
    cycle_px: float | None = 4.0  # forward-backward check: the match predicted back lands within cycle_px (px)
    chunk: int = 1024  # queries per network matching call (memory: chunk * fine map cells scores)
    # the softmax temperature at test time as a factor of the network's (< 1: sharper distributions, whose
    # expectation leans less toward the fine window's centre; sigma is of the same distribution). 0.1: train_long's
    # checkpoint at step 1200 (T = 0.05) gave herz-jesus pose AUC@10 43.6 against 26.6 at 1 (step 400: 41.3, 11.7)
    temperature_factor: float = 0.1
    # null: the predicted points as they are (anywhere in image 1); a px value: each snapped to image 1's nearest
    # keypoint within it (others dropped, each keypoint once by the lowest sigma): keypoint matches, as the export
    # writes them
    snap_px: float | None = None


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


class CapsSoftMatcher:
    """``matcher=caps_soft``: :func:`~capslight.features.soft_matching.caps_soft_match` with the network of a
    ``caps`` method (its ``CapsMethod.dense_maps`` memo: each image through the network once)."""

    needs_images = True

    def __init__(self, method, sigma_max: float | None = None, top_k: int | None = None,
                 cycle_px: float | None = 4.0, chunk: int = 1024, temperature_factor: float = 0.1,
                 snap_px: float | None = None, name: str = "caps_soft"):
        from capslight.features.soft_matching import check_soft_options

        if not hasattr(method, "dense_maps") or getattr(method, "caps", None) is None:
            raise ValueError(f"matcher=caps_soft needs method caps (the CAPS network matches), not method "
                             f"{getattr(method, 'name', method)!r}")
        if getattr(method, "frames", None) is not None:
            raise ValueError("matcher=caps_soft does not search the frames of method.frame_rotations_deg / "
                             "method.frame_scales; turn the frame search off or use matcher=mnn")
        check_soft_options(sigma_max, top_k, cycle_px)
        if chunk < 1:
            raise ValueError(f"matcher.chunk={chunk} must be >= 1")
        if not (np.isfinite(temperature_factor) and temperature_factor > 0):
            raise ValueError(f"matcher.temperature_factor={temperature_factor} must be > 0")
        if snap_px is not None and not (np.isfinite(snap_px) and snap_px > 0):
            raise ValueError(f"matcher.snap_px={snap_px} must be > 0 (or null: the predicted points as they are)")
        self.name, self.method = name, method
        self.temperature_factor = float(temperature_factor)
        self.snap_px = None if snap_px is None else float(snap_px)
        self.sigma_max = None if sigma_max is None else float(sigma_max)
        self.top_k = None if top_k is None else int(top_k)
        self.cycle_px = None if cycle_px is None else float(cycle_px)
        self.chunk = int(chunk)

    def __call__(self, feats0: dict, feats1: dict, images=None) -> PointMatches | Matches:
        from capslight.features.soft_matching import caps_soft_match, snap_to_keypoints

        if images is None or len(images) != 2:
            raise ValueError("matcher=caps_soft matches the images themselves: call it with images=(image0, image1)")
        maps = [self.method.dense_maps(im() if callable(im) else im) for im in images]
        for i, (f, mp) in enumerate(zip((feats0, feats1), maps)):
            hw = tuple(int(v) for v in f.get("image_hw", mp.image_hw))
            if hw != tuple(mp.image_hw):
                raise ValueError(f"matcher=caps_soft: image {i} is {mp.image_hw[1]}x{mp.image_hw[0]} but its "
                                 f"features were extracted from a {hw[1]}x{hw[0]} image")
        pm = caps_soft_match(self.method.caps, maps[0], maps[1], feats0["keypoints"], sigma_max=self.sigma_max,
                             top_k=self.top_k, cycle_px=self.cycle_px, chunk=self.chunk,
                             temperature_factor=self.temperature_factor)
        if self.snap_px is None:
            return pm
        idx, rows = snap_to_keypoints(pm, feats1["keypoints"], self.snap_px)
        # distances: sigma (sorts like a dissimilarity); scores() is then 1 / (1 + sigma), as for PointMatches
        return Matches(idx, pm.sigma[rows].astype(np.float32), np.ones(len(rows), np.float32))

    def config(self) -> dict[str, Any]:
        return {"name": self.name, "sigma_max": self.sigma_max, "top_k": self.top_k, "cycle_px": self.cycle_px,
                "temperature_factor": self.temperature_factor, "snap_px": self.snap_px}


MATCHERS: dict[str, type] = {
    "mnn": MNNMatcherConfig,
    "ratio": RatioMatcherConfig,
    "lightglue": LightGlueMatcherConfig,
    "caps_soft": CapsSoftMatcherConfig,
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
    if name == "caps_soft":
        return CapsSoftMatcher(method, sigma_max=get("sigma_max"), top_k=get("top_k"), cycle_px=get("cycle_px", 4.0),
                               chunk=int(get("chunk", 1024)), temperature_factor=float(get("temperature_factor", 0.1)),
                               snap_px=get("snap_px"))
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


def match_features(feats0: dict, feats1: dict, match: dict | None = None, method=None,
                   images=None) -> Matches | PointMatches:
    """Match two feature dicts with the matcher that ``match`` describes: a matcher config with ``name`` (a JSON-able
    dict, so it can key a prediction cache), or, without ``name``, :func:`mutual_nn_match`'s keywords (``ratio``,
    ``max_distance``, ``mutual``: the mutual-NN matcher). ``method``: the method that made the features (it picks
    LightGlue's weights; the network of ``caps_soft``). ``images``: the two images (arrays, or callables that load
    them, called only by a matcher that needs them: ``caps_soft``, which returns :class:`PointMatches`)."""
    match = dict(match or {})
    if "name" not in match:
        match = {"name": "mnn", **match}
    matcher = build_matcher(match, method)
    if getattr(matcher, "needs_images", False):
        return matcher(feats0, feats1, images=images)
    return matcher(feats0, feats1)


def pair_match_array(feats0: dict, feats1: dict, match: dict | None = None, method=None, images=None) -> np.ndarray:
    """:func:`match_features` as one array, the prediction cache's entry of a pair: ``(M, 2)`` int64 keypoint
    indices (:class:`Matches`) or ``(M, 4)`` float64 point matches (:meth:`PointMatches.to_array`)."""
    m = match_features(feats0, feats1, match, method, images)
    return m.to_array() if isinstance(m, PointMatches) else np.asarray(m.indices, np.int64)


def match_points(matches: np.ndarray, feats0: dict, feats1: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The matched points ``(xy0 (M, 2), xy1 (M, 2), sigma (M,) or None)`` of a :func:`pair_match_array` array:
    keypoint pairs for ``(M, 2)`` integer indices (sigma None), image 0's keypoints and the predicted points of
    image 1 for ``(M, 4)`` float point matches."""
    a = np.asarray(matches)
    k0 = np.asarray(feats0["keypoints"], np.float32).reshape(-1, 2)
    if np.issubdtype(a.dtype, np.integer) or (a.ndim == 2 and a.shape[1] == 2 and len(a) == 0):
        a = a.reshape(-1, 2).astype(np.int64)
        return k0[a[:, 0]], np.asarray(feats1["keypoints"], np.float32).reshape(-1, 2)[a[:, 1]], None
    pm = PointMatches.from_array(a)
    return k0[pm.query], pm.xy1, pm.sigma


def register_matcher_configs(group: str = "matcher") -> None:
    """Store each matcher's schema in Hydra's ConfigStore as ``<group>/<name>_schema`` (the YAML files of the group
    list it first in their defaults, so a misspelt key fails at compose time)."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    for name, node in MATCHERS.items():
        cs.store(group=group, name=f"{name}_schema", node=node)
