"""``capslight-data SUBCOMMAND key=value ...``: build, convert, check and summarise shards.

Subcommands and their keys (defaults in brackets):

* ``synth out=DIR [pairs=1000 seed=0 height=240 width=320 pairs_per_shard=250 keypoints=1024 workers=2
  photometric=true val_pairs=pairs/10 test_pairs=pairs/10 inplane_deg=0 scale_range=1,1 exposure_range=1,1
  textures=photos pairs_per_scene=None splits=train,val,test]`` (inplane_deg to pairs_per_scene: the generator
  levers of ``capslight.data.synth.SynthOptions``, off by default: in-plane roll up to +-inplane_deg per view,
  focal-length factor in scale_range=lo,hi per view, exposure factor in exposure_range=lo,hi per view,
  textures=photos|procedural|mixed, at most pairs_per_scene pairs per rendered scene; splits: which splits to
  build, e.g. ``splits=train`` for a training set whose runs validate and test on another build)
* ``megadepth root=DIR out=DIR [max_size=None max_rotation_deg=80 keypoints=1024 pairs_per_shard=1000
  scenes=None pixel_offset=0.5]`` (``scenes`` comma-separated)
* ``colmap model=DIR images=DIR out=DIR [scene=None min_shared=50 max_pairs=None max_size=None keypoints=1024
  pixel_offset=0.5]``
* ``pairs pairs=FILE images=DIR out=DIR [scene=None max_size=None keypoints=1024]``
* ``photos images=DIR out=DIR [scene=None max_size=640 min_shared=30 pairs_per_image=20 min_rotation_deg=0
  max_rotation_deg=80 val_fraction=0.1 seed=0 exhaustive_max=50 sequential_overlap=10 camera_model=SIMPLE_RADIAL
  single_camera=true keypoints=1024 overwrite=false verbose=false]`` — your own photos -> SfM -> shards
  (``out`` outside ``images``; ``overwrite=true`` replaces only an earlier photos output)
  (``capslight.data.photos``); prints a summary and writes ``out/summary.json``
* ``corpus root=DIR out=DIR [val_scenes=a,b | val_fraction=0.2] [split_seed=0 strict=false verbose=false]
  [photos keys: max_size=640 min_shared=30 pairs_per_image=20 min_rotation_deg=0 max_rotation_deg=80 seed=0
  exhaustive_max=50 sequential_overlap=10 camera_model=SIMPLE_RADIAL single_camera=true keypoints=1024]`` — every
  scene folder ``root/<scene>/images/`` through ``photos``, split by scene into ``out/train`` and ``out/val``; a
  failing scene is named and the rest go on; a rerun keeps the scenes already built with the same images and
  options; prints the table and writes ``out/summary.json`` and ``out/summary.md`` (``capslight.data.corpus``)
* ``corpus-root manifest=FILE root=DIR [sources=DIR verify_only=false]`` — rebuild a corpus root from a manifest
  (``conf/corpus/real_v1.yaml``) and checkouts ``sources/<owner>/<name>`` of its repositories, naming every sha256
  mismatch; ``verify_only=true`` checks a root against the manifest
* ``check path=GLOB [decode=true]`` — exits 1 naming every bad shard and key (an SfM points file
  ``sfm/points.h5`` of ``photos`` is validated as one; a folder without any ``.h5`` file exits 2)
* ``info path=GLOB``

An unknown key, a missing required key or a malformed value exits with status 2 and a message naming the key.
"""

from __future__ import annotations

import glob
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["main", "SPECS"]

_REQ = object()  # marks a required key


def _bool(v: str) -> bool:
    if v.lower() in ("1", "true", "yes", "on"):
        return True
    if v.lower() in ("0", "false", "no", "off"):
        return False
    raise ValueError(f"not a boolean: {v!r}")


def _opt(t: Callable[[str], Any]) -> Callable[[str], Any]:
    return lambda v: None if v.lower() in ("none", "null", "") else t(v)


def _names(v: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in v.split(",") if n.strip())
    if not names:
        raise ValueError(f"not a comma-separated list of names: {v!r}")
    return names


def _range(v: str) -> tuple[float, float]:
    parts = v.split(",")
    if len(parts) != 2:
        raise ValueError(f"not lo,hi: {v!r}")
    return float(parts[0]), float(parts[1])


SPECS: dict[str, dict[str, tuple[Callable[[str], Any], Any]]] = {
    "synth": {"out": (str, _REQ), "pairs": (int, 1000), "seed": (int, 0), "height": (int, 240),
              "width": (int, 320), "pairs_per_shard": (int, 250), "keypoints": (int, 1024), "workers": (int, 2),
              "photometric": (_bool, True), "val_pairs": (_opt(int), None), "test_pairs": (_opt(int), None),
              "inplane_deg": (float, 0.0), "scale_range": (_range, (1.0, 1.0)),
              "exposure_range": (_range, (1.0, 1.0)), "textures": (str, "photos"),
              "pairs_per_scene": (_opt(int), None), "splits": (_names, ("train", "val", "test"))},
    "megadepth": {"root": (str, _REQ), "out": (str, _REQ), "max_size": (_opt(int), None),
                  "max_rotation_deg": (_opt(float), 80.0), "keypoints": (int, 1024),
                  "pairs_per_shard": (int, 1000), "scenes": (_opt(str), None), "pixel_offset": (float, 0.5)},
    "colmap": {"model": (str, _REQ), "images": (str, _REQ), "out": (str, _REQ), "scene": (_opt(str), None),
               "min_shared": (int, 50), "max_pairs": (_opt(int), None), "max_size": (_opt(int), None),
               "max_rotation_deg": (_opt(float), None), "keypoints": (int, 1024), "pixel_offset": (float, 0.5)},
    "pairs": {"pairs": (str, _REQ), "images": (str, _REQ), "out": (str, _REQ), "scene": (_opt(str), None),
              "max_size": (_opt(int), None), "keypoints": (int, 1024)},
    "photos": {"images": (str, _REQ), "out": (str, _REQ), "scene": (_opt(str), None), "max_size": (_opt(int), 640),
               "min_shared": (int, 30), "pairs_per_image": (_opt(int), 20), "min_rotation_deg": (float, 0.0),
               "max_rotation_deg": (_opt(float), 80.0), "val_fraction": (float, 0.1), "seed": (int, 0),
               "exhaustive_max": (int, 50), "sequential_overlap": (int, 10), "camera_model": (str, "SIMPLE_RADIAL"),
               "single_camera": (_bool, True), "keypoints": (int, 1024), "overwrite": (_bool, False),
               "verbose": (_bool, False)},
    "corpus": {"root": (str, _REQ), "out": (str, _REQ), "val_scenes": (_opt(_names), None),
               "val_fraction": (_opt(float), None), "split_seed": (int, 0), "strict": (_bool, False),
               "max_size": (_opt(int), 640), "min_shared": (int, 30), "pairs_per_image": (_opt(int), 20),
               "min_rotation_deg": (float, 0.0), "max_rotation_deg": (_opt(float), 80.0), "seed": (int, 0),
               "exhaustive_max": (int, 50), "sequential_overlap": (int, 10), "camera_model": (str, "SIMPLE_RADIAL"),
               "single_camera": (_bool, True), "keypoints": (int, 1024), "verbose": (_bool, False)},
    "corpus-root": {"manifest": (str, _REQ), "root": (str, _REQ), "sources": (_opt(str), None),
                    "verify_only": (_bool, False)},
    "check": {"path": (str, _REQ), "decode": (_bool, True)},
    "info": {"path": (str, _REQ)},
}


class UsageError(ValueError):
    pass


def parse_args(argv: list[str]) -> tuple[str, dict[str, Any]]:
    """``["synth", "out=d", "pairs=8"]`` -> ``("synth", {...all keys with defaults...})``."""
    if not argv or argv[0] in ("-h", "--help", "help"):
        raise UsageError(__doc__ or "")
    cmd, rest = argv[0], argv[1:]
    if cmd not in SPECS:
        raise UsageError(f"unknown subcommand {cmd!r}; one of {', '.join(SPECS)}")
    spec = SPECS[cmd]
    vals: dict[str, Any] = {}
    for a in rest:
        if "=" not in a:
            raise UsageError(f"{cmd}: argument {a!r} is not key=value")
        k, v = a.split("=", 1)
        if k not in spec:
            raise UsageError(f"{cmd}: unknown key {k!r} (known: {', '.join(spec)})")
        try:
            vals[k] = spec[k][0](v)
        except ValueError as e:
            raise UsageError(f"{cmd}: bad value for {k}: {e}") from None
    for k, (_, default) in spec.items():
        if k not in vals:
            if default is _REQ:
                raise UsageError(f"{cmd}: missing required key {k}=...")
            vals[k] = default
    return cmd, vals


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

    from capslight.data.check import shard_info

    rows = [shard_info(p) for p in _paths(a["path"])]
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
    return 0


def run(cmd: str, a: dict) -> int:
    if cmd == "synth":
        from capslight.data.synth import synth_main

        return synth_main(a)
    if cmd == "megadepth":
        from capslight.data.converters import convert_megadepth

        s = convert_megadepth(a["root"], a["out"], max_size=a["max_size"], max_rotation_deg=a["max_rotation_deg"],
                              num_keypoints=a["keypoints"], pairs_per_shard=a["pairs_per_shard"],
                              scenes=a["scenes"].split(",") if a["scenes"] else None, pixel_offset=a["pixel_offset"])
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
    try:
        cmd, a = parse_args(argv)
    except UsageError as e:
        print(f"capslight-data: {e}", file=sys.stderr)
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
