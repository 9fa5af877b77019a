"""The README, the records under ``docs/results/`` and ``experiments/INDEX.md`` agree with each other and with git.

- every ``experiments/...`` path the README or a docs page cites is committed (the sweep-jobs rule of
  ``.gitignore``, ``experiments/*/*/*/``, had twice kept cited cells out of git);
- every committed run lies in a folder ``experiments/<study>/<YYYY-MM-DD>-<commit>-<machine>[-<variant>]/`` and has
  a row in ``experiments/INDEX.md``, and every row points at a committed folder and at a record that exists;
- every relative link of the README, the docs and the index resolves: the file exists and a ``#anchor`` names a
  heading of it (GitHub's anchors);
- no committed text file of the README, ``docs/`` or ``experiments/`` holds an absolute machine path;
- the README names no internal work rounds, sessions or issues, and no commit hashes (those live in the records).
"""

from __future__ import annotations

import fnmatch
import re
import shutil
import subprocess
from pathlib import Path, PurePosixPath

import pytest

ROOT = Path(__file__).resolve().parents[1]
MACHINES = ("xeon", "epyc-avx2", "epyc-avx512bf16")
RUN_NAME = re.compile(r"^\d{4}-\d{2}-\d{2}-[0-9a-f]{7}-(" + "|".join(map(re.escape, MACHINES)) + r")(-[a-z0-9.-]+)?$")
ABSOLUTE = re.compile(r"(?<![\w.~<>-])/(?:work|tmp|root|home|Users|scratch)/")
TEXT_SUFFIXES = {".md", ".txt", ".json", ".yaml", ".yml", ".csv", ".py", ".sh", ".toml", ".cfg", ".log"}


def _git_files(*paths: str) -> list[str]:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip(f"{ROOT} is not a git checkout: the committed files cannot be listed")
    out = subprocess.run(["git", "ls-files", *paths], cwd=ROOT, capture_output=True, text=True, check=True)
    return out.stdout.splitlines()


def _tracked() -> list[str]:
    return _git_files("experiments")


def _doc_pages() -> list[str]:
    """The README, every committed markdown page under docs/ and the experiments index."""
    return ["README.md", *[f for f in _git_files("docs") if f.endswith(".md")], "experiments/INDEX.md"]


# ----------------------------------------------------------------------------------------- cited experiments paths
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


def test_every_experiments_path_the_readme_and_the_records_cite_is_committed():
    tracked = _tracked()
    missing, n = {}, 0
    for page in _doc_pages():
        cited = _cited((ROOT / page).read_text())
        n += len(cited)
        if bad := [p for p in cited if not _resolves(p, tracked)]:
            missing[page] = bad
    assert n > 20, "the records cite their measured folders"
    assert not missing, f"pages cite experiments paths that are not committed (check .gitignore): {missing}"


# ------------------------------------------------------------------------------------------- headings and links
def _strip_code_blocks(text: str) -> str:
    return re.sub(r"^```.*?^```", "", text, flags=re.M | re.S)


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation but ``-`` and ``_`` dropped, spaces to ``-``."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading.strip())  # a link in a heading: its text
    return re.sub(r"[^\w\- ]", "", text.lower()).replace(" ", "-")


def _anchors(text: str) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for m in re.finditer(r"^#{1,6}\s+(.+?)\s*#*\s*$", _strip_code_blocks(text), flags=re.M):
        base = _slug(m.group(1))
        k = seen.get(base, 0)
        seen[base] = k + 1
        out.add(base if k == 0 else f"{base}-{k}")
    return out


def _links(text: str) -> list[str]:
    """The targets of the markdown links and images of ``text`` outside code blocks (web links left out)."""
    targets = re.findall(r"\]\(([^)\s]+)\)", _strip_code_blocks(text))
    return [t for t in targets if not re.match(r"^[a-z][a-z0-9+.-]*:", t)]


def _broken_link(page: str, target: str, tracked: set[str]) -> str | None:
    path, _, anchor = target.partition("#")
    if path:
        rel = PurePosixPath(page).parent / path
        parts: list[str] = []
        for part in rel.parts:
            if part == "..":
                if not parts:
                    return "leaves the repository"
                parts.pop()
            elif part != ".":
                parts.append(part)
        resolved = "/".join(parts)
        is_dir = any(f.startswith(resolved.rstrip("/") + "/") for f in tracked)
        if resolved not in tracked and not is_dir:
            return f"{resolved} is not committed"
    else:
        resolved = page
    if anchor:
        if not resolved.endswith(".md"):
            return "an anchor into a file that is not markdown"
        if anchor not in _anchors((ROOT / resolved).read_text()):
            return f"{resolved} has no heading with the anchor #{anchor}"
    return None


def test_heading_anchors_follow_github():
    assert _slug("What `make train` gives") == "what-make-train-gives"
    assert _slug("The descriptor's coarse weight") == "the-descriptors-coarse-weight"
    assert _slug("The fresh-clone `make train-long` at temperature 0.05") == (
        "the-fresh-clone-make-train-long-at-temperature-005")
    assert _anchors("# A\n## A\n```\n# not a heading\n```\n### B: c") == {"a", "a-1", "b-c"}
    assert _links("[x](#a) ![p](d/p.png) [w](https://e.org) `[c](#code)` \n```\n[y](#z)\n```") == [
        "#a", "d/p.png", "#code"]


def test_every_link_of_the_readme_the_docs_and_the_index_resolves():
    tracked = set(_git_files())
    broken = []
    for page in _doc_pages():
        for target in _links((ROOT / page).read_text()):
            if why := _broken_link(page, target, tracked):
                broken.append(f"{page}: ({target}) {why}")
    assert not broken, "\n".join(broken)


def test_readme_cross_references_are_links():
    """A cross-reference of the README is a heading link, not a quoted section name."""
    text = _strip_code_blocks((ROOT / "README.md").read_text())
    quoted = re.findall(r'\(?"[A-Z][^"\n]{3,60}"\)?\s+(?:below|above)', text)
    assert not quoted, f"quoted cross-references in README.md (make them heading links): {quoted}"
    assert len(_links(text)) > 20


# ------------------------------------------------------------------------------------------- runs and the index
def _run_folders(tracked: list[str]) -> dict[str, list[str]]:
    """``experiments/<study>/<run>`` -> its files; files outside a run folder map to themselves."""
    runs: dict[str, list[str]] = {}
    for f in tracked:
        parts = f.split("/")
        if len(parts) == 2 and parts[1] in ("README.md", "INDEX.md"):
            continue
        key = "/".join(parts[:3]) if len(parts) >= 4 else f
        runs.setdefault(key, []).append(f)
    return runs


def _index_rows() -> list[tuple[str, str]]:
    """(run folder, record link) of every row of experiments/INDEX.md's run table."""
    rows = []
    for line in (ROOT / "experiments" / "INDEX.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 7 or not line.startswith("|") or set(cells[0]) <= set("-: "):
            continue
        run = re.findall(r"\]\(([^)]+)\)", cells[1])
        record = re.findall(r"\]\(([^)]+)\)", cells[-1])
        if run and record:
            rows.append((run[0], record[0]))
    return rows


def test_every_committed_run_follows_the_naming_scheme():
    runs = _run_folders(_tracked())
    loose = [k for k in runs if len(k.split("/")) != 3 or k in runs[k]]
    assert not loose, f"files outside a run folder experiments/<study>/<run>/: {loose}"
    bad = [k for k in runs if not RUN_NAME.match(k.split("/")[2])]
    assert not bad, f"run folders not named <YYYY-MM-DD>-<commit7>-<{'|'.join(MACHINES)}>[-<variant>]: {bad}"


def test_the_index_lists_every_run_and_each_row_points_at_a_run_and_a_record():
    runs = set(_run_folders(_tracked()))
    rows = _index_rows()
    listed = {"experiments/" + run.strip("/") for run, _ in rows}
    assert not (runs - listed), f"run folders missing from experiments/INDEX.md: {sorted(runs - listed)}"
    assert not (listed - runs), f"experiments/INDEX.md rows without a committed folder: {sorted(listed - runs)}"
    assert len(listed) == len(rows), "a run folder has two rows in experiments/INDEX.md"
    not_records = [rec for _, rec in rows if not rec.split("#")[0].startswith("../docs/results/")]
    assert not not_records, f"records outside docs/results/: {not_records}"
    # that each record link resolves is the link test's


# ------------------------------------------------------------------------------------------ what the text says
def test_no_committed_text_holds_an_absolute_machine_path():
    offenders = []
    for f in _git_files("README.md", "docs", "experiments"):
        if PurePosixPath(f).suffix not in TEXT_SUFFIXES:
            continue
        try:
            text = (ROOT / f).read_text()
        except (UnicodeDecodeError, FileNotFoundError):
            continue
        if m := ABSOLUTE.search(text):
            line = text.count("\n", 0, m.start()) + 1
            offenders.append(f"{f}:{line}")
    assert not offenders, f"absolute machine paths (use ../shared/, <clone-NAME>/ or <scratch>/): {offenders}"


def test_absolute_path_pattern():
    assert ABSOLUTE.search('"root": "/work/run7/x"') and ABSOLUTE.search("in /tmp/mt") and ABSOLUTE.search("/root/a")
    assert not ABSOLUTE.search("../shared/data/pose") and not ABSOLUTE.search("<scratch>/h11_cache")
    assert not ABSOLUTE.search("experiments/make_train/x/") and not ABSOLUTE.search("a/work/b")


def test_the_readme_names_no_work_rounds_issues_or_commits():
    text = (ROOT / "README.md").read_text()
    internal = re.findall(r"\b(?:issue|session|round)s?\s+#?\d+", text, flags=re.I)
    assert not internal, f"README.md names internal work units: {internal}"
    hashes = [h for h in re.findall(r"\b[0-9a-f]{7,40}\b", text) if re.search(r"\d", h) and re.search("[a-f]", h)]
    hashes = [h for h in hashes if not any(h in p for p in re.findall(r"[\w./-]*experiments/[\w./-]+", text))]
    assert not hashes, f"README.md names commits (they belong in the records): {hashes}"
