"""The tests mirror the packages: a test folder ``tests/<name>/`` exists only for a package ``capslight.<name>``, and
the test files at the top of ``tests/`` are about top-level modules or the project as a whole."""

from __future__ import annotations

from pathlib import Path

TESTS = Path(__file__).resolve().parent
SRC = TESTS.parent / "src" / "capslight"
NOT_PACKAGES = {"helpers", "__pycache__"}  # shared test helpers, not a mirror of a package
TOP_LEVEL = {"test_cli_args.py": "cli_args.py", "test_geometry.py": "geometry.py",
             # the project as a whole: its import graph, its documents, its layout, its wheel, its test suite's guards
             "test_import_graph.py": None, "test_readme_paths.py": None, "test_layout.py": None, "test_wheel.py": None,
             "test_suite_guards.py": None}


def test_every_test_folder_mirrors_a_package():
    folders = {p.name for p in TESTS.iterdir() if p.is_dir()} - NOT_PACKAGES
    packages = {p.name for p in SRC.iterdir() if p.is_dir() and any(p.glob("*.py"))}
    assert folders, "no test folder found"
    assert sorted(folders - packages) == [], f"test folders with no package of that name under {SRC}"
    for f in folders:
        assert any((TESTS / f).glob("test_*.py")), f"tests/{f}/ holds no test file"
        assert (TESTS / f / "__init__.py").is_file(), f"tests/{f}/ needs an __init__.py (unique module names)"


def test_top_level_test_files_are_about_top_level_modules_or_the_project():
    files = {p.name for p in TESTS.glob("test_*.py")}
    assert sorted(files - TOP_LEVEL.keys()) == [], "a test of a package belongs under tests/<package>/"
    for test, module in TOP_LEVEL.items():
        if module is not None:
            assert (SRC / module).is_file(), f"{test} tests {module}, which is not in {SRC}"
