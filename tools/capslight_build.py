"""The build backend: setuptools' own (``setuptools.build_meta``, re-exported), with a ``build_py`` that also puts
the top-level ``conf/`` into the wheel, as ``capslight/_conf`` (pyproject: ``[tool.setuptools.cmdclass]``).

``conf/`` stays at the top of the repository (where Hydra users look for it); a non-editable install (a wheel,
``pip install .``) has no source tree, so the CLIs find the copy through Hydra's ``pkg://capslight._conf``
(``capslight.config.conf_search_path``). Editable installs read the repository's ``conf/`` and get no copy.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from setuptools.build_meta import *  # noqa: F403  (the PEP 517 hooks)
from setuptools.build_meta import __all__ as _hooks
from setuptools.command.build_py import build_py

__all__ = [*_hooks, "BuildPyWithConf"]

ROOT = Path(__file__).resolve().parents[1]


class BuildPyWithConf(build_py):
    def run(self) -> None:
        super().run()
        if self.editable_mode:
            return
        dst = Path(self.build_lib) / "capslight" / "_conf"
        if dst.exists():
            shutil.rmtree(dst)
        shutil.copytree(ROOT / "conf", dst, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        (dst / "__init__.py").write_text('"""The Hydra configs (a copy of the repository\'s conf/)."""\n')
