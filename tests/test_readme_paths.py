"""Every ``experiments/...`` path the README cites is committed: the measured numbers' files must reach a fresh
clone. The sweep-jobs rule of ``.gitignore`` (``experiments/*/*/*/``) had twice kept cited cells out of git."""

from __future__ import annotations

import fnmatch
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tracked() -> list[str]:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip(f"{ROOT} is not a git checkout: the committed files cannot be listed")
    out = subprocess.run(["git", "ls-files", "experiments"], cwd=ROOT, capture_output=True, text=True, check=True)
    return out.stdout.splitlines()


def _cited(text: str) -> list[str]:
    """The backticked ``experiments/...`` paths of ``text``, trailing punctuation dropped."""
    return sorted({m.rstrip(".,;:)") for m in re.findall(r"`(experiments/[^`\s]+)`", text)})


def _expand(path: str) -> list[str]:
    """``a.{json,md}`` -> ``a.json``, ``a.md`` (one brace group); a ``<placeholder>`` names no file: none."""
    if "<" in path:
        return []
    m = re.search(r"\{([^{}]*)\}", path)
    return [path[: m.start()] + alt + path[m.end():] for alt in m.group(1).split(",")] if m else [path]


def _resolves(path: str, tracked: list[str]) -> bool:
    return all(_resolves_one(p, tracked) for p in _expand(path))


def _resolves_one(path: str, tracked: list[str]) -> bool:
    pattern = path.rstrip("/")
    if any(c in pattern for c in "*?["):
        return any(fnmatch.fnmatch(f, pattern) or fnmatch.fnmatch(f, pattern + "/*") for f in tracked)
    return any(f == pattern or f.startswith(pattern + "/") for f in tracked)


def test_cited_paths_are_parsed_from_backticks():
    text = "see `experiments/a/b/`, `experiments/c/*_x/results.md`. and `experiments/d.md`; not experiments/e"
    assert _cited(text) == ["experiments/a/b/", "experiments/c/*_x/results.md", "experiments/d.md"]
    tracked = ["experiments/a/b/results.md", "experiments/c/s0_x/results.md"]
    assert _resolves("experiments/a/b/", tracked) and _resolves("experiments/c/*_x/results.md", tracked)
    assert not _resolves("experiments/d.md", tracked) and not _resolves("experiments/a", ["experiments/ab/c"])
    assert _expand("experiments/q.{json,md}") == ["experiments/q.json", "experiments/q.md"]
    assert _expand("experiments/<device>.json") == []
    assert not _resolves("experiments/a/b/results.{md,csv}", tracked)


def test_every_experiments_path_the_readme_cites_is_committed():
    tracked = _tracked()
    cited = _cited((ROOT / "README.md").read_text())
    assert len(cited) > 20, "the README cites its measured folders"
    missing = [p for p in cited if not _resolves(p, tracked)]
    assert not missing, f"README.md cites experiments paths that are not committed (check .gitignore): {missing}"
