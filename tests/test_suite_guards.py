"""The suite's own up-front guard (tests/conftest.py): the free-disk check names the folder the suite writes to,
--basetemp included."""

from __future__ import annotations

import shutil
from collections import namedtuple
from types import SimpleNamespace

import pytest

from tests import conftest

_Usage = namedtuple("_Usage", "total used free")


def _session(basetemp):
    return SimpleNamespace(config=SimpleNamespace(option=SimpleNamespace(basetemp=basetemp)))


def test_disk_check_reads_basetemp_and_names_it(tmp_path, monkeypatch):
    """With --basetemp (a folder pytest has yet to create), the check measures the disk that holds it and, when it is
    short, stops the session naming that folder; with room it lets the session start."""
    seen = []

    def usage(path, free):
        seen.append(path)
        return _Usage(10 * free, 9 * free, free)

    base = tmp_path / "not" / "yet"
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(p, conftest.MIN_FREE_TEMP_BYTES // 4))
    with pytest.raises(pytest.exit.Exception) as e:
        conftest.pytest_sessionstart(_session(str(base)))
    assert seen == [tmp_path] and str(tmp_path) in str(e.value) and "--basetemp" in str(e.value)
    assert e.value.returncode == 3
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(p, 2 * conftest.MIN_FREE_TEMP_BYTES))
    conftest.pytest_sessionstart(_session(str(base)))  # enough room: no exit
    assert seen[-1] == tmp_path
