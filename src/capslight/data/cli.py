"""``capslight-data SUBCOMMAND key=value ...``: build, convert, check and summarise shards.

Subcommands (``capslight-data SUBCOMMAND --help`` lists each one's keys, types, defaults and meaning):

* ``synth out=DIR`` - the embedded synthetic dataset (``capslight.data.synth``), with its generator levers;
* ``megadepth root=DIR out=DIR``, ``colmap model=DIR images=DIR out=DIR``, ``pairs pairs=FILE images=DIR
  out=DIR`` - converters (``capslight.data.converters``);
* ``photos images=DIR out=DIR`` - your own photos -> SfM -> shards (``capslight.data.photos``);
* ``corpus root=DIR out=DIR`` - every scene folder ``root/<scene>/images/`` through ``photos``, split by scene
  (``capslight.data.corpus``); ``corpus-root manifest=FILE root=DIR`` rebuilds or verifies a corpus root;
* ``check path=GLOB`` - exits 1 naming every bad shard and key; ``info path=GLOB`` - a table of the shards.

Arguments follow Hydra's override grammar, as ``capslight-train`` (:mod:`capslight.cli_args`): lists as
``splits=[train,val]`` (or ``splits=train,val``), ``null`` for None. An unknown key, a missing required key or a
malformed value exits with status 2 and a message naming the key.
"""

from __future__ import annotations

import dataclasses
import glob
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from capslight.cli_args import REQUIRED, UsageError, option, parse_args, render_help, wants_help

__all__ = ["main", "SUBCOMMANDS"]

PROG = "capslight-data"


@dataclass
class SynthArgs:
    """Render the embedded synthetic dataset (pose pairs with depth) into out/{train,val,test}; a rerun keeps the
    shards already built with the same options. inplane_deg to pairs_per_scene are the generator levers of
    capslight.data.synth.SynthOptions, off by default."""

    out: str = option(REQUIRED, help="dataset folder to write")
    pairs: int = option(1000, help="training pairs")
    seed: int = option(0, help="random seed of the scenes, cameras and photometric changes")
    height: int = option(240, help="image height (px)")
    width: int = option(320, help="image width (px)")
    pairs_per_shard: int = option(250, help="pairs per HDF5 shard")
    keypoints: int = option(1024, help="SIFT keypoints stored per image")
    workers: int = option(2, help="render processes")
    photometric: bool = option(True, help="photometric changes between the two views")
    val_pairs: int | None = option(None, help="validation pairs (null: pairs/10, at least 8)")
    test_pairs: int | None = option(None, help="test pairs (null: pairs/10, at least 8)")
    inplane_deg: float = option(0.0, help="in-plane roll up to +-inplane_deg per view")
    scale_range: tuple[float, float] = option((1.0, 1.0), help="focal-length factor [lo,hi] per view")
    exposure_range: tuple[float, float] = option((1.0, 1.0), help="exposure factor [lo,hi] per view")
    textures: str = option("photos", help="photos | procedural | mixed")
    pairs_per_scene: int | None = option(None, help="at most this many pairs per rendered scene (null: no limit)")
    splits: tuple[str, ...] = option(("train", "val", "test"),
                                     help="splits to build, e.g. [train] for a training set tested on another build")


@dataclass
class MegadepthArgs:
    """Convert a MegaDepth-layout root (per-scene undistorted images, depth and poses) into shards."""

    root: str = option(REQUIRED, help="MegaDepth root folder")
    out: str = option(REQUIRED, help="folder to write the shards to")
    max_size: int | None = option(None, help="longer image side after resizing (null: as stored)")
    max_rotation_deg: float | None = option(80.0, help="drop pairs rotated by more than this (null: keep all)")
    keypoints: int = option(1024, help="SIFT keypoints stored per image")
    pairs_per_shard: int = option(1000, help="pairs per HDF5 shard")
    scenes: tuple[str, ...] | None = option(None, help="scenes to convert, e.g. [0015,0022] (null: all)")
    pixel_offset: float = option(0.5, help="added to the source's pixel coordinates (0.5: integers at centres)")


@dataclass
class ColmapArgs:
    """Convert a COLMAP model (cameras, images, points3D) and its images into shards of co-visible pairs."""

    model: str = option(REQUIRED, help="COLMAP sparse model folder")
    images: str = option(REQUIRED, help="image folder of the model")
    out: str = option(REQUIRED, help="folder to write the shards to")
    scene: str | None = option(None, help="scene name stored in the shards (null: the model's parent folder name)")
    min_shared: int = option(50, help="a pair needs this many shared 3D points")
    max_pairs: int | None = option(None, help="at most this many pairs (null: all)")
    max_size: int | None = option(None, help="longer image side after resizing (null: as stored)")
    max_rotation_deg: float | None = option(None, help="drop pairs rotated by more than this (null: keep all)")
    keypoints: int = option(1024, help="SIFT keypoints stored per image")
    pixel_offset: float = option(0.5, help="added to COLMAP's pixel coordinates (0.5: integers at centres)")


@dataclass
class PairsArgs:
    """Convert a SuperGlue pairs file (two images per line with intrinsics and relative pose) into shards."""

    pairs: str = option(REQUIRED, help="pairs file")
    images: str = option(REQUIRED, help="image folder the pairs file names images in")
    out: str = option(REQUIRED, help="folder to write the shards to")
    scene: str | None = option(None, help="scene name stored in the shards (null: the pairs file's folder name)")
    max_size: int | None = option(None, help="longer image side after resizing (null: as stored)")
    keypoints: int = option(1024, help="SIFT keypoints stored per image")


@dataclass
class SfmOptions:
    """The settings of ``capslight-data photos`` that ``corpus`` passes to it for every scene."""

    max_size: int | None = option(640, help="longer image side of the undistorted images (null: as is)")
    min_shared: int = option(30, help="a pair needs this many shared 3D points")
    pairs_per_image: int | None = option(20, help="at most this many pairs per image (null: all)")
    min_rotation_deg: float = option(0.0, help="drop pairs rotated by less than this")
    max_rotation_deg: float | None = option(80.0, help="drop pairs rotated by more than this (null: keep all)")
    seed: int = option(0, help="random seed of the pair choice")
    exhaustive_max: int = option(50, help="exhaustive matching up to this many images, sequential above")
    sequential_overlap: int = option(10, help="neighbours of sequential matching")
    camera_model: str = option("SIMPLE_RADIAL", help="COLMAP camera model")
    single_camera: bool = option(True, help="one camera for all the images of a scene")
    keypoints: int = option(1024, help="SIFT keypoints stored per image")
    verbose: bool = option(False, help="print COLMAP's log")


@dataclass
class PhotosArgs(SfmOptions):
    """Your own photos -> SfM (pycolmap) -> shards in out/train and out/val; prints a summary and writes
    out/summary.json. out lies outside images; overwrite=true replaces only an earlier photos output."""

    images: str = option(REQUIRED, help="folder of the photos")
    out: str = option(REQUIRED, help="folder to write (outside images)")
    scene: str | None = option(None, help="scene name stored in the shards (null: the photos' folder name)")
    val_fraction: float = option(0.1, help="fraction of the pairs held out as out/val (seed: and of the split)")
    overwrite: bool = option(False, help="replace an earlier photos output in out")


@dataclass
class CorpusArgs(SfmOptions):
    """Every scene folder root/<scene>/images/ through photos, split by scene into out/train and out/val; a failing
    scene is named and the rest go on; a rerun keeps the scenes already built with the same images and options;
    prints the table and writes out/summary.json and out/summary.md. The SfM keys are photos' for every scene."""

    root: str = option(REQUIRED, help="folder of scene folders <scene>/images/")
    out: str = option(REQUIRED, help="folder to write out/train and out/val to")
    val_scenes: tuple[str, ...] | None = option(None, help="scenes held out as out/val, e.g. [a,b]")
    val_fraction: float | None = option(None, help="or: this fraction of the scenes held out (null: the default)")
    split_seed: int = option(0, help="random seed of the scene split (with val_fraction)")
    strict: bool = option(False, help="exit 1 when any scene failed")


@dataclass
class CorpusRootArgs:
    """Rebuild a corpus root from a manifest (conf/corpus/real_v1.yaml) and checkouts sources/<owner>/<name> of its
    repositories, naming every sha256 mismatch; verify_only=true checks a root against the manifest."""

    manifest: str = option(REQUIRED, help="corpus manifest (YAML)")
    root: str = option(REQUIRED, help="corpus root to build or verify")
    sources: str | None = option(None, help="folder of the repositories' checkouts (needed unless verify_only)")
    verify_only: bool = option(False, help="only check root against the manifest")


@dataclass
class CheckArgs:
    """Exit 1 naming every bad shard and key (an SfM points file sfm/points.h5 of photos is validated as one); a
    folder without any .h5 file exits 2."""

    path: str = option(REQUIRED, help="a shard, a folder (every .h5 below it) or a glob")
    decode: bool = option(True, help="decode every stored image too")


@dataclass
class InfoArgs:
    """A table of the shards: pairs, images, scenes, rotation, overlap, source, size."""

    path: str = option(REQUIRED, help="a shard, a folder (every .h5 below it) or a glob")


SUBCOMMANDS: dict[str, type] = {"synth": SynthArgs, "megadepth": MegadepthArgs, "colmap": ColmapArgs,
                                "pairs": PairsArgs, "photos": PhotosArgs, "corpus": CorpusArgs,
                                "corpus-root": CorpusRootArgs, "check": CheckArgs, "info": InfoArgs}


def _usage() -> str:
    lines = [f"usage: {PROG} SUBCOMMAND key=value ...  ({PROG} SUBCOMMAND --help lists its keys)", "",
             "subcommands:"]
    w = max(map(len, SUBCOMMANDS))
    for name, schema in SUBCOMMANDS.items():
        first = " ".join((schema.__doc__ or "").split()).split(". ")[0].split("; ")[0].rstrip(".")
        lines.append(f"  {name:<{w}}  {first}")
    return "\n".join(lines)


def parse(argv: list[str]) -> tuple[str, dict[str, Any]]:
    """``["synth", "out=d", "pairs=8"]`` -> ``("synth", {...all keys with defaults...})``."""
    if not argv or argv[0] in ("-h", "--help", "help"):
        raise UsageError(_usage())
    cmd, rest = argv[0], argv[1:]
    if cmd not in SUBCOMMANDS:
        raise UsageError(f"unknown subcommand {cmd!r}; one of {', '.join(SUBCOMMANDS)}")
    try:
        args = parse_args(SUBCOMMANDS[cmd], rest)
    except UsageError as e:
        raise UsageError(f"{cmd}: {e}") from None
    return cmd, {f.name: getattr(args, f.name) for f in dataclasses.fields(args)}


def _paths(pattern: str) -> list[Path]:
    p = Path(pattern)
    if p.is_dir():
        found = sorted(q for q in p.rglob("*.h5") if q.is_file())
        if not found:  # checking nothing must not read as a pass
            raise UsageError(f"path={pattern}: no shard found (no *.h5 file in the folder or below it)")
        return found
    found = sorted(Path(m) for m in glob.glob(pattern, recursive=True) if not m.endswith(".tmp"))
    if not found:
        raise UsageError(f"path={pattern}: no shard matches")
    return found


def _check(a: dict) -> int:
    from rich.console import Console
    from rich.table import Table

    from capslight.data.check import check_path

    con = Console()
    bad: dict[Path, list[tuple[str, str]]] = {}
    for p in _paths(a["path"]):
        kind, probs = check_path(p, decode=a["decode"])
        table = Table(title=str(p) if kind == "shard" else f"{p} (SfM points of capslight-data photos)",
                      show_lines=False)
        table.add_column("key")
        table.add_column("status")
        if probs:
            bad[p] = probs
            for k, msg in probs:
                table.add_row(k, f"[red]{msg}[/red]")
        else:
            table.add_row("all", "[green]ok[/green]")
        con.print(table)
    if bad:
        for p, probs in bad.items():
            for k, msg in probs:
                print(f"BAD {p} [{k}] {msg}", file=sys.stderr)
        print(f"{len(bad)} bad shard(s)", file=sys.stderr)
        return 1
    return 0


def _info(a: dict) -> int:
    from rich.console import Console
    from rich.table import Table

    from capslight.data.check import is_sfm_points, shard_info

    paths = _paths(a["path"])
    # a photos output holds its SfM points beside the shards (out/sfm/points.h5): named, not read as a shard
    points = [p for p in paths if is_sfm_points(p)]
    shards = [p for p in paths if p not in points]
    if not shards:
        raise UsageError(f"path={a['path']}: no shard found (only SfM points files: {', '.join(map(str, points))})")
    rows = [shard_info(p) for p in shards]
    table = Table(title="capslight shards")
    cols = ["shard", "pairs", "images", "scenes", "rotation_deg_median", "rotation_deg_max", "overlap_median",
            "source", "megabytes"]
    for c in cols:
        table.add_column(c)
    for r in rows:
        table.add_row(*[f"{r[c]:.1f}" if isinstance(r[c], float) else str(r[c]) for c in cols])
    table.add_row("TOTAL", str(sum(r["pairs"] for r in rows)), str(sum(r["images"] for r in rows)),
                  str(sum(r["scenes"] for r in rows)), "", "", "", "", f"{sum(r['megabytes'] for r in rows):.1f}")
    Console().print(table)
    for p in points:
        print(f"{p}: SfM points of capslight-data photos, not a shard (capslight-data check validates it)")
    return 0


def run(cmd: str, a: dict) -> int:
    if cmd == "synth":
        from capslight.data.synth import synth_main

        if not a["splits"]:
            raise UsageError("splits=[]: no split to build (known: train, val, test)")
        return synth_main(a)
    if cmd == "megadepth":
        from capslight.data.converters import convert_megadepth

        s = convert_megadepth(a["root"], a["out"], max_size=a["max_size"], max_rotation_deg=a["max_rotation_deg"],
                              num_keypoints=a["keypoints"], pairs_per_shard=a["pairs_per_shard"],
                              scenes=list(a["scenes"]) if a["scenes"] else None, pixel_offset=a["pixel_offset"])
        print(f"{s['scenes']} scene(s), {s['pairs']} pairs in {len(s['shards'])} shard(s); dropped "
              f"{s['dropped_rotation']} (rotation) and {s['dropped_missing']} (unknown image)")
        return 0
    if cmd == "colmap":
        from capslight.data.converters import convert_colmap

        s = convert_colmap(a["model"], a["images"], a["out"], scene=a["scene"], min_shared=a["min_shared"],
                           max_pairs=a["max_pairs"], max_size=a["max_size"], max_rotation_deg=a["max_rotation_deg"],
                           num_keypoints=a["keypoints"], pixel_offset=a["pixel_offset"])
        print(f"{s['images']} posed images, {s['pairs']} pairs in {len(s['shards'])} shard(s)")
        return 0
    if cmd == "pairs":
        from capslight.data.converters import convert_pairs_file

        s = convert_pairs_file(a["pairs"], a["images"], a["out"], scene=a["scene"], max_size=a["max_size"],
                               num_keypoints=a["keypoints"])
        print(f"{s['pairs']} pairs, {s['images']} images ({s['inconsistent']} pose-inconsistent pair(s)) in "
              f"{len(s['shards'])} shard(s)")
        return 0
    if cmd == "photos":
        from capslight.data.photos import photos_main

        return photos_main(a)
    if cmd == "corpus":
        from capslight.data.corpus import corpus_main

        return corpus_main(a)
    if cmd == "corpus-root":
        from capslight.data.corpus import corpus_root_main

        return corpus_root_main(a)
    if cmd == "check":
        return _check(a)
    if cmd == "info":
        return _info(a)
    raise UsageError(cmd)  # pragma: no cover


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) > 1 and argv[0] in SUBCOMMANDS and wants_help(argv[1:]):
        print(render_help(SUBCOMMANDS[argv[0]], f"{PROG} {argv[0]}"))
        return 0
    if argv[:1] in (["-h"], ["--help"], ["help"]):
        print(_usage())
        return 0
    try:
        cmd, a = parse(argv)
    except UsageError as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2
    try:
        return run(cmd, a)
    except UsageError as e:
        print(f"capslight-data {cmd}: {e}", file=sys.stderr)
        return 2
    except ValueError as e:
        print(f"capslight-data {cmd}: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
