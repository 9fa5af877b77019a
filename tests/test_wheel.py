"""The wheel carries conf/ (as capslight/_conf): a non-editable install composes both CLIs' configs from outside
the repository, with no source tree to find."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile

import pytest

from tests.conftest import REPO_ROOT


def _run(args, **kw):
    p = subprocess.run(args, capture_output=True, text=True, timeout=300, **kw)
    assert p.returncode == 0, (args, p.stdout[-3000:], p.stderr[-3000:])
    return p.stdout


@pytest.fixture(scope="module")
def installed_wheel(tmp_path_factory):
    """(the install prefix, a working directory outside the repo, the environment that runs the install)."""
    tmp_path = tmp_path_factory.mktemp("wheel")
    # Build with this environment's setuptools (no download), as `pip wheel --no-deps` would.
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(tmp_path / "w"),
          str(REPO_ROOT)], cwd=tmp_path)
    (wheel,) = (tmp_path / "w").glob("capslight-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    conf = {p.relative_to(REPO_ROOT / "conf").as_posix() for p in (REPO_ROOT / "conf").rglob("*.yaml")}
    assert {f"capslight/_conf/{c}" for c in conf} <= names
    assert "hydra_plugins/capslight_sweeper/filtered_sweeper.py" in names
    if (REPO_ROOT / "src/capslight/pretrained/caps.pt").is_file():
        assert "capslight/pretrained/caps.pt" in names  # CAPS() with no checkpoint works from the wheel too
    # Install it alone (--no-deps) into a throwaway prefix; the dependencies come from this environment.
    target = tmp_path / "site"
    _run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-compile", "-q", "--target", str(target),
          str(wheel)], cwd=tmp_path)
    work = tmp_path / "elsewhere"
    work.mkdir()
    # The wheel's copy comes first on the path (this environment's editable source path, if any, after it).
    env = {**os.environ, "PYTHONPATH": str(target), "HYDRA_FULL_ERROR": "1"}
    env.pop("CAPSLIGHT_CONF", None)
    where = _run([sys.executable, "-c", "import capslight.config as c; print(c.__file__); "
                  "print(c.conf_search_path())"], cwd=work, env=env).split()
    assert where[0].startswith(str(target)) and where[1] == "pkg://capslight._conf", where
    return target, work, env


@pytest.mark.parametrize("tool, needle", [("capslight-train", "supervision:"), ("capslight-eval", "benchmark:")])
def test_wheel_install_composes_its_configs_outside_the_repo(installed_wheel, tool, needle):
    target, work, env = installed_wheel
    out = _run([str(target / "bin" / tool), "--cfg", "job"], cwd=work, env=env)
    assert needle in out, (tool, out[-2000:])
    assert not list(work.iterdir())  # --cfg writes nothing


def test_wheel_install_has_the_sweeper_plugin(installed_wheel):
    target, work, env = installed_wheel
    out = _run([str(target / "bin" / "capslight-train"), "--cfg", "hydra", "experiment=ablate"], cwd=work, env=env)
    assert "FilteredSweeper" in out and "gt_l2" in out


@pytest.mark.parametrize("tool, args, needle", [("capslight-extract", ["--help"], "max_keypoints"),
                                                ("capslight-data", ["synth", "--help"], "pairs_per_shard")])
def test_wheel_install_key_value_clis_list_their_keys(installed_wheel, tool, args, needle):
    """The console scripts that are not Hydra apps take key=value too; their --help lists the keys."""
    target, work, env = installed_wheel
    out = _run([str(target / "bin" / tool), *args], cwd=work, env=env)
    assert needle in out and "key=value" in out, (tool, out[-2000:])
