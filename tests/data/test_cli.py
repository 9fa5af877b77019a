"""``capslight-data``: key=value parsing, synth, check (good, truncated, corrupt shards), info."""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest

from capslight.data.check import check_shard
from capslight.data.cli import main
from tests.conftest import break_shard


def test_unknown_and_missing_keys_fail_naming_the_key(capsys, tmp_path):
    assert main(["synth", f"out={tmp_path}", "pairz=3"]) == 2
    assert "unknown key 'pairz'" in capsys.readouterr().err
    assert main(["synth"]) == 2
    assert "missing required key(s): out=" in capsys.readouterr().err
    assert main(["synth", f"out={tmp_path}", "pairs=many"]) == 2
    assert "bad value for pairs" in capsys.readouterr().err
    assert main(["nosuch"]) == 2
    assert main(["synth", f"out={tmp_path}", "--pairs", "3"]) == 2  # one command style: no flags
    assert "write pairs=..." in capsys.readouterr().err


def test_list_keys_take_hydra_lists_and_the_comma_form(tmp_path):
    from capslight.data.cli import parse

    _, a = parse(["synth", f"out={tmp_path}", "scale_range=[0.8,1.25]", "splits=train"])
    assert a["scale_range"] == (0.8, 1.25) and a["splits"] == ("train",)
    _, b = parse(["synth", f"out={tmp_path}", "scale_range=0.8,1.25", "splits=train,val", "val_pairs=null"])
    assert b["scale_range"] == (0.8, 1.25) and b["splits"] == ("train", "val") and b["val_pairs"] is None
    _, c = parse(["megadepth", f"root={tmp_path}", f"out={tmp_path}", "scenes=[0015,0022]", "max_size=640"])
    assert c["scenes"] == ("0015", "0022") and c["max_size"] == 640 and c["max_rotation_deg"] == 80.0


def test_help_lists_the_subcommands_and_each_ones_keys(capsys):
    import dataclasses

    from capslight.data.cli import SUBCOMMANDS

    assert main(["--help"]) == 0
    text = capsys.readouterr().out
    assert all(f"  {name} " in text for name in SUBCOMMANDS)
    for name, schema in SUBCOMMANDS.items():
        assert main([name, "--help"]) == 0
        text = capsys.readouterr().out
        for f in dataclasses.fields(schema):
            assert f"  {f.name} " in text and f.metadata["help"] in text, (name, f.name)


def test_synth_info_check_via_cli(tmp_path, capsys):
    out = tmp_path / "ds"
    assert main(["synth", f"out={out}", "pairs=4", "val_pairs=3", "test_pairs=3", "workers=1", "keypoints=128"]) == 0
    text = capsys.readouterr().out
    assert "train:     4 pairs" in text and (out / ".complete").is_file()
    assert main(["info", f"path={out}"]) == 0
    assert "TOTAL" in capsys.readouterr().out
    assert main(["check", f"path={out}/*/*.h5"]) == 0


def _bad_copies(src, folder):
    folder.mkdir()
    trunc = folder / "truncated.h5"
    data = src.read_bytes()
    trunc.write_bytes(data[: len(data) // 2])
    corrupt = folder / "corrupt.h5"
    shutil.copy(src, corrupt)
    break_shard(corrupt, image=1, garbage=b"\x89PNG not really", nan_pose_at=(2, 1, 3))
    missing = folder / "missing.h5"
    shutil.copy(src, missing)
    with h5py.File(missing, "a") as f:
        del f["images/K"]
    old = folder / "old.h5"
    shutil.copy(src, old)
    with h5py.File(old, "a") as f:
        f.attrs["format_version"] = 0
    return trunc, corrupt, missing, old


def test_check_reports_each_bad_shard_and_key(tiny_synth, tmp_path, capsys):
    src = next((tiny_synth / "val").glob("*.h5"))
    trunc, corrupt, missing, old = _bad_copies(src, tmp_path / "bad")
    shutil.copy(src, tmp_path / "bad" / "good.h5")
    assert check_shard(tmp_path / "bad" / "good.h5") == []
    assert [k for k, _ in check_shard(trunc)] == ["file"]
    assert set(k for k, _ in check_shard(corrupt)) == {"encoded/000001", "images/T_w2c[2]"}
    assert [k for k, _ in check_shard(missing)] == ["images/K"]
    assert [k for k, _ in check_shard(old)] == ["attrs/format_version"]
    assert main(["check", f"path={tmp_path / 'bad'}/*.h5"]) == 1
    err = capsys.readouterr().err
    for p, key in ((trunc, "file"), (corrupt, "encoded/000001"), (corrupt, "images/T_w2c[2]"),
                   (missing, "images/K"), (old, "attrs/format_version")):
        assert f"BAD {p} [{key}]" in err
    assert "good.h5" not in err and "4 bad shard(s)" in err


def test_check_flags_degenerate_baseline(tmp_path):
    import h5py

    from capslight.data.shards import ShardWriter

    img = np.zeros((16, 16, 3), np.uint8)
    T = np.eye(4)
    T1 = T.copy()
    T1[0, 3] = 1.0
    with ShardWriter(tmp_path / "rot.h5") as w:  # the writer refuses a pure rotation: made by another tool below
        a = w.add_image(img, np.diag([10.0, 10.0, 1.0]), T, name="a", scene="s")
        b = w.add_image(img, np.diag([10.0, 10.0, 1.0]), T1, name="b", scene="s")
        w.add_pair(a, b)
    with h5py.File(tmp_path / "rot.h5", "a") as f:
        T2 = T.copy()
        T2[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
        f["images/T_w2c"][1] = T2
    assert [k for k, _ in check_shard(tmp_path / "rot.h5")] == ["pairs[0]"]


@pytest.mark.parametrize("cmd", ["megadepth", "colmap", "pairs"])
def test_converters_fail_cleanly_on_missing_input(tmp_path, capsys, cmd):
    args = {"megadepth": [f"root={tmp_path}/none", f"out={tmp_path}/o"],
            "colmap": [f"model={tmp_path}/none", f"images={tmp_path}", f"out={tmp_path}/o"],
            "pairs": [f"pairs={tmp_path}/none.txt", f"images={tmp_path}", f"out={tmp_path}/o"]}[cmd]
    assert main([cmd, *args]) == 1
    assert "none" in capsys.readouterr().err


def test_check_of_a_folder_without_shards_fails_naming_it(tmp_path, capsys):
    empty = tmp_path / "empty"
    (empty / "train").mkdir(parents=True)
    (empty / "notes.txt").write_text("no shards here")
    assert main(["check", f"path={empty}"]) == 2
    err = capsys.readouterr().err
    assert f"path={empty}: no shard found" in err
