"""The :class:`Benchmark` protocol, its registry, and what the benchmarks share (run context, cache, tables, plots).

A benchmark is one module: a config dataclass (a subclass of :class:`BenchmarkConfig`, its own fields typed, so a
misspelt key fails when Hydra composes), and a class with ``name``, ``Config``, ``run``, ``table`` and ``plots``,
decorated with ``@register_benchmark``; its module is listed in :data:`BENCHMARK_MODULES` and its YAML
``conf/benchmark/<name>.yaml`` starts from the ``<name>_schema`` the registry stores in Hydra's ConfigStore.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Protocol

import numpy as np

from capslight.benchmarks.cache import NullCache, PredictionCache, code_identity
from capslight.features.methods import Method, fingerprint
from capslight.registry import Registry

__all__ = ["Benchmark", "BenchmarkConfig", "RunContext", "register_benchmark", "benchmark_class", "benchmark_names",
           "BENCHMARK_MODULES", "SequencesConfig", "CurvesConfig", "MethodBenchmark", "run_each", "sequence_matches",
           "markdown_table", "pct", "curve_plot", "match_figure"]

# Modules whose import registers benchmarks (a new benchmark file adds its module here).
BENCHMARK_MODULES = ["capslight.benchmarks.hpatches", "capslight.benchmarks.pck", "capslight.benchmarks.homography",
                     "capslight.benchmarks.pose", "capslight.benchmarks.sfm", "capslight.benchmarks.shard_pairs"]
BENCHMARKS = Registry("benchmark", BENCHMARK_MODULES)


@dataclass
class BenchmarkConfig:
    """What every benchmark's config has."""

    name: str = "???"
    root: str | None = None  # data folder (or shard file / glob for shards)
    max_keypoints: int | None = None  # overrides method.max_keypoints (homography: 1000, SuperPoint's protocol)
    resize: int | None = None  # longer image side the methods see (None: native size, the published numbers)


@dataclass
class SequencesConfig(BenchmarkConfig):
    """The HPatches-layout benchmarks' config."""

    max_sequences: int | None = None


@dataclass
class CurvesConfig(SequencesConfig):
    """Sequences benchmarks that report a curve over pixel thresholds (MMA, PCK)."""

    thresholds: list[float] = field(default_factory=lambda: [float(t) for t in range(1, 11)])  # px


@dataclass
class RunContext:
    """What a run gives its benchmark: matcher settings, the cache, the output folder, progress bars."""

    match_kwargs: dict[str, Any] = field(default_factory=dict)
    cache_dir: str | None = None  # None: no cache
    output_dir: Path = Path(".")
    progress: bool = True

    def cache(self, cfg: BenchmarkConfig, method: Method):
        """The prediction cache of (benchmark, method): a folder keyed by the method config, the matcher, the
        data folder and the code (:func:`~capslight.benchmarks.cache.code_identity`; its entries by the content of
        their images); :class:`NullCache` without ``cache_dir``."""
        if self.cache_dir is None:
            return NullCache()
        root = str(Path(cfg.root).resolve())
        identity = {"method": method.config(), "bench": {"match": self.match_kwargs, "root": root},
                    "code": code_identity()}
        fp = fingerprint(identity)
        return PredictionCache(Path(self.cache_dir) / cfg.name / f"{method.name}-{fp}", fingerprint=f"{fp}:{root}",
                               config=identity)


def sequence_matches(seq, method: Method, cache, match_kwargs: dict) -> tuple[list[dict], dict[int, np.ndarray]]:
    """The features of the six images of an HPatches-layout ``seq`` and the matches of each pair (1, k), ``{k:
    matches}`` for k = 2..6 (``match_kwargs``: :func:`~capslight.features.matcher_registry.match_features`; the
    arrays of :func:`~capslight.features.matcher_registry.pair_match_array`, read with
    :func:`~capslight.features.matcher_registry.match_points`), through ``cache`` (entries keyed by the image files'
    content)."""
    from capslight.features.matcher_registry import pair_match_array
    from capslight.image import read_image

    paths = seq.image_paths
    feats = [cache.features(f"{seq.name}/{i + 1}", lambda p=p: method.extract(read_image(p)), source=p)
             for i, p in enumerate(paths)]
    matches = {k: cache.matches(f"{seq.name}/1_{k}", lambda k=k: pair_match_array(
        feats[0], feats[k - 1], match_kwargs, method,
        images=(lambda: read_image(paths[0]), lambda k=k: read_image(paths[k - 1]))),
        source=(paths[0], paths[k - 1])) for k in range(2, 7)}
    return feats, matches


def run_each(cfg: BenchmarkConfig, methods: dict[str, Method], ctx: RunContext, evaluate, cached: bool = True):
    """``{name: evaluate(method, cache)}``, each method with its prediction cache (none when not ``cached``)."""
    out = {}
    for n, m in methods.items():
        with ctx.cache(cfg, m) if cached else NullCache() as cache:
            out[n] = evaluate(m, cache)
    return out


class MethodBenchmark:
    """The skeleton of a benchmark with one result per method: ``run`` loads the data once (:meth:`load`) and calls
    :meth:`evaluate` for each method with its prediction cache; ``table`` has a row per (method, split) of
    ``results[method][field][split]`` (values per threshold, as percentages) and :meth:`extra` columns; ``plots``
    draws the ``curve`` of ``field`` over ``thresholds_key`` (when ``curve`` is set) and, with ``match_figures``,
    each method's matches of the first pair. Subclasses override what differs."""

    name: ClassVar[str]
    Config: ClassVar[type[BenchmarkConfig]]
    cached: ClassVar[bool] = True  # False: no prediction cache (e.g. dense maps, too large to keep)
    field: ClassVar[str] = ""
    thresholds_key: ClassVar[str] = "thresholds"
    column: ClassVar[str] = "{:g}"  # table header of a threshold
    extra_head: ClassVar[tuple[str, ...]] = ()
    curve: ClassVar[str | None] = None  # label of the curve plot
    match_figures: ClassVar[bool] = False

    def load(self, cfg: BenchmarkConfig) -> Any:
        """What every method is evaluated on (read once); ``None`` by default."""
        return None

    def evaluate(self, cfg: BenchmarkConfig, method: Method, ctx: RunContext, cache, data: Any) -> dict:
        raise NotImplementedError

    def extra(self, result: dict, split: str) -> list[str]:
        return []

    def run(self, cfg: BenchmarkConfig, methods: dict[str, Method], ctx: RunContext) -> dict:
        data = self.load(cfg)
        return run_each(cfg, methods, ctx, lambda m, cache: self.evaluate(cfg, m, ctx, cache, data), self.cached)

    def table(self, results: dict) -> str:
        ths = next(iter(results.values()))[self.thresholds_key]
        head = ["method", "split"] + [self.column.format(t) for t in ths] + list(self.extra_head)
        return markdown_table(head, [[name, split] + [pct(x) for x in v] + self.extra(r, split)
                                     for name, r in results.items() for split, v in r[self.field].items()])

    def plots(self, cfg: BenchmarkConfig, results: dict, methods: dict[str, Method], ctx: RunContext) -> list[Path]:
        out = []
        if self.curve:
            out.append(curve_plot(results, self.field, self.thresholds_key, self.curve,
                                  ctx.output_dir / f"{self.name}_{self.field}.png"))
        if self.match_figures:
            out += [match_figure(cfg.root, m, ctx.match_kwargs, ctx.output_dir) for m in methods.values()]
        return out


class Benchmark(Protocol):
    name: ClassVar[str]
    Config: ClassVar[type[BenchmarkConfig]]

    def run(self, cfg: BenchmarkConfig, methods: dict[str, Method], ctx: RunContext) -> dict:
        """The results (JSON-able), usually ``{method name: result}``."""
        ...

    def table(self, results: dict) -> str:
        """A markdown table, one row (or one per split) per method."""
        ...

    def plots(self, cfg: BenchmarkConfig, results: dict, methods: dict[str, Method], ctx: RunContext) -> list[Path]:
        """PNG files written to ``ctx.output_dir``."""
        ...


def register_benchmark(cls):
    """Class decorator; the class has ``name`` and ``Config``."""
    return BENCHMARKS.add(cls.name, cls)


def benchmark_names() -> tuple[str, ...]:
    return BENCHMARKS.names()


def benchmark_class(name: str) -> type[Benchmark]:
    return BENCHMARKS.get(name)


# ---------------------------------------------------------------------------------------------- tables, plots
def pct(v: float | None) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * v:.1f}"


def markdown_table(head: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def curve_plot(results: dict[str, dict], field_: str, thresholds_key: str, label: str, path: Path) -> Path:
    """One panel per split: ``results[method][field_][split]`` against ``results[method][thresholds_key]``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    splits = list(next(iter(results.values()))[field_])
    fig, axes = plt.subplots(1, len(splits), figsize=(4 * len(splits), 3.5), squeeze=False)
    for ax, split in zip(axes[0], splits):
        for name, r in results.items():
            if split in r[field_]:
                ax.plot(r[thresholds_key], r[field_][split], marker="o", ms=3, label=name)
        ax.set_title(f"{label} ({split})")
        ax.set_xlabel("threshold [px]")
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
    axes[0][0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def match_figure(root: str, method: Method, match_kwargs: dict, out_dir: Path) -> Path:
    """Matches of the first pair of an HPatches-layout root (green: correct at 3 px, red: wrong)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from capslight.benchmarks.datasets import list_sequences, load_sequence
    from capslight.benchmarks.metrics import warp_points
    from capslight.features.matcher_registry import match_points, pair_match_array
    from capslight.image import read_image

    seq = load_sequence(list_sequences(root)[0])
    im0, im1 = read_image(seq.image_paths[0]), read_image(seq.image_paths[1])
    f0, f1 = method.extract(im0), method.extract(im1)
    p0, p1, _ = match_points(pair_match_array(f0, f1, match_kwargs, method, images=(im0, im1)), f0, f1)
    ok = np.linalg.norm(warp_points(p0, seq.homographies[2]) - p1, axis=1) <= 3
    h = max(im0.shape[0], im1.shape[0])
    canvas = np.zeros((h, im0.shape[1] + im1.shape[1], 3), np.uint8)
    canvas[: im0.shape[0], : im0.shape[1]] = im0
    canvas[: im1.shape[0], im0.shape[1]:] = im1
    fig, ax = plt.subplots(figsize=(12, 12 * h / canvas.shape[1]))
    ax.imshow(canvas)
    sel = np.random.default_rng(0).permutation(len(p0))[:300]
    for i in sel:
        ax.plot([p0[i, 0], p1[i, 0] + im0.shape[1]], [p0[i, 1], p1[i, 1]], lw=0.5, color="lime" if ok[i] else "red")
    ax.set_title(f"{method.name}: {seq.name} 1-2, {int(ok.sum())}/{len(p0)} correct at 3 px")
    ax.axis("off")
    p = out_dir / f"matches_{method.name}_{seq.name}.png"
    fig.savefig(p, dpi=80, bbox_inches="tight")
    plt.close(fig)
    return p
