"""capslight.cli_args: ``key=value`` in Hydra's override grammar against a typed dataclass, and ``--help`` from it;
every capslight command line that is not Hydra's own (capslight-data, capslight-extract, the perf bench, the weights
export, the sweep aggregation) parses with it."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from dataclasses import dataclass

import pytest

from capslight.cli_args import REQUIRED, UsageError, option, parse_args, render_help


@dataclass
class Args:
    """A test schema."""

    out: str = option(REQUIRED, help="folder to write")
    count: int = option(3, help="how many")
    rate: float | None = option(None, help="a rate")
    span: tuple[float, float] = option((1.0, 1.0), help="lo and hi")
    names: tuple[str, ...] = option(("a", "b"), help="some names")
    sizes: list[list[int]] | None = option(None, help="[[H,W],...]")
    flag: bool = option(True, help="on or off")
    scene: str | None = option(None, help="a name")


def test_defaults_and_hydra_values():
    a = parse_args(Args, ["out=x"])
    assert a == Args(out="x", count=3, rate=None, span=(1.0, 1.0), names=("a", "b"), sizes=None, flag=True,
                     scene=None)
    b = parse_args(Args, ["out='my photos'", "count=5", "rate=0.5", "span=[0.8,1.25]", "names=[c]",
                          "sizes=[[240,320]]", "flag=false", "scene=null"])
    assert (b.out, b.count, b.rate, b.span, b.names, b.sizes, b.flag) == ("my photos", 5, 0.5, (0.8, 1.25), ("c",),
                                                                          [[240, 320]], False)
    c = parse_args(Args, ["out=x", "span=0.8,1.25", "names=c", "count=4", "count=6"])  # the last one counts
    assert c.span == (0.8, 1.25) and c.names == ("c",) and c.count == 6
    assert parse_args(Args, ["out=0001", "scene=1e3"]).scene == "1e3"  # a text key keeps what was typed
    assert parse_args(Args, ["out=0001"]).out == "0001"
    d = parse_args(Args, ["out=Fotos/Köln,2024#1", "scene=a,b"])  # outside the grammar: a text key as typed
    assert d.out == "Fotos/Köln,2024#1" and d.scene == "a,b"


def test_a_misspelt_key_is_named_with_the_valid_keys():
    with pytest.raises(UsageError, match=r"unknown key 'cuont' \(did you mean count\?\); valid keys: out, count, "
                                         r"rate, span, names, sizes, flag, scene"):
        parse_args(Args, ["out=x", "cuont=2"])


@pytest.mark.parametrize("arg, msg", [
    ("count=many", r"bad value for count \(int\): many"),
    ("rate=None", r"bad value for rate \(float \| None\).*null is written null"),
    ("span=[1,2,3]", r"bad value for span \(tuple\[float, float\]\).*2 values expected, 3 given"),
    ("span=[a,b]", r"bad value for span"),
    ("flag=maybe", r"bad value for flag \(bool\)"),
    ("count=1,2", r"count: '1,2' is a sweep; this command runs once"),
])
def test_a_bad_value_names_its_key(arg, msg):
    with pytest.raises(UsageError, match=msg):
        parse_args(Args, ["out=x", arg])


def test_required_keys_flags_and_other_words_fail_naming_them():
    with pytest.raises(UsageError, match=r"missing required key\(s\): out="):
        parse_args(Args, ["count=2"])
    with pytest.raises(UsageError, match=r"'--count': this command takes key=value arguments, not flags: write "
                                         r"count=\.\.\."):
        parse_args(Args, ["out=x", "--count", "2"])
    with pytest.raises(UsageError, match=r"argument 'x' is not key=value"):
        parse_args(Args, ["x"])
    with pytest.raises(UsageError, match=r"only key=value"):
        parse_args(Args, ["out=x", "+count=2"])
    with pytest.raises(UsageError, match=r"not key=value in Hydra's override grammar"):
        parse_args(Args, ["out=x", "count=a)b"])


def test_help_lists_every_key_with_type_default_and_doc():
    text = render_help(Args, "prog")
    assert text.startswith("usage: prog [key=value ...]") and "A test schema." in text
    lines = {line.split()[0]: line for line in text.splitlines() if line.startswith("  ")}
    assert list(lines) == [f.name for f in dataclasses.fields(Args)]
    for f in dataclasses.fields(Args):
        assert f.metadata["help"] in lines[f.name]
    assert "str" in lines["out"] and "(required)" in lines["out"]
    assert "int" in lines["count"] and " 3 " in lines["count"]
    assert "float | None" in lines["rate"] and "null" in lines["rate"]
    assert "tuple[float, float]" in lines["span"] and "[1.0,1.0]" in lines["span"]
    assert "list[list[int]] | None" in lines["sizes"] and "true" in lines["flag"]


def _schemas():
    from capslight.data.cli import SUBCOMMANDS
    from capslight.features.export import ExtractArgs
    from capslight.perf.config import BenchConfig
    from capslight.pretrained import WeightsArgs
    from capslight.training.aggregate import AggregateArgs

    return {"extract": ExtractArgs, "perf": BenchConfig, "pretrained": WeightsArgs, "aggregate": AggregateArgs,
            **{f"data {k}": v for k, v in SUBCOMMANDS.items()}}


def test_every_cli_schema_documents_every_key():
    for name, schema in _schemas().items():
        for f in dataclasses.fields(schema):
            assert f.metadata.get("help"), (name, f.name)
        text = render_help(schema, name)
        assert all(f"  {f.name} " in text for f in dataclasses.fields(schema)), name


@pytest.mark.parametrize("module, extra", [("capslight.features.export", []), ("capslight.perf", []),
                                           ("capslight.pretrained", []), ("capslight.data.cli", ["synth"]),
                                           ("capslight.training.aggregate", [])])
def test_each_cli_help_lists_its_keys(module, extra):
    out = subprocess.run([sys.executable, "-m", module, *extra, "--help"], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    schema = {"capslight.features.export": "extract", "capslight.perf": "perf", "capslight.pretrained": "pretrained",
              "capslight.data.cli": "data synth", "capslight.training.aggregate": "aggregate"}[module]
    for f in dataclasses.fields(_schemas()[schema]):
        assert f"  {f.name} " in out.stdout, (module, f.name)


def test_extract_matches_without_pairs_is_a_named_error(tmp_path, capsys):
    from capslight.features.export import main

    (tmp_path / "images").mkdir()
    with pytest.raises(SystemExit) as e:
        main([f"images={tmp_path / 'images'}", f"output={tmp_path / 'f.h5'}", f"matches={tmp_path / 'm.h5'}"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert f"matches={tmp_path / 'm.h5'} needs pairs=FILE" in err  # silently ignored before
    with pytest.raises(SystemExit):
        main([f"images={tmp_path / 'images'}", f"output={tmp_path / 'f.h5'}", "--method", "sift"])
    assert "write method=..." in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([f"images={tmp_path / 'images'}", f"output={tmp_path / 'f.h5'}", "method=surf"])
    assert "method='surf' is not one of" in capsys.readouterr().err
    assert not (tmp_path / "f.h5").exists() and not (tmp_path / "m.h5").exists()
