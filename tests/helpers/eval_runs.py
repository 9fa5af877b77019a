"""Running ``capslight-eval`` in-process on composed configs, one run per variant of the overrides, and checking
that it and ``capslight-extract`` refuse bad arguments by name."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any


def run_eval_variants(base: Sequence[str], variants: Mapping[str, Sequence[str]], out: Path) -> dict[str, Any]:
    """Compose the ``eval`` config from ``base`` plus each variant's overrides, write each run to ``out/<name>`` and
    return ``{name: run_eval's results}`` (per method)."""
    from hydra import compose, initialize_config_dir
    from omegaconf import open_dict

    from capslight.benchmarks.cli import CONF_DIR, run_eval

    results = {}
    for name, extra in variants.items():
        with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
            cfg = compose("eval", overrides=[*base, *extra])
        with open_dict(cfg):
            cfg.output_dir = str(out / name)
        results[name] = run_eval(cfg)
    return results


def assert_eval_refuses(base: Sequence[str], cases: Sequence[tuple[Sequence[str], str]]) -> None:
    """Each ``(overrides, culprit)``: ``run_eval`` on ``base`` plus the overrides raises a ``ValueError`` whose message
    matches the ``culprit`` pattern."""
    import pytest
    from hydra import compose, initialize_config_dir

    from capslight.benchmarks.cli import CONF_DIR, run_eval

    for extra, culprit in cases:
        with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
            bad = compose("eval", overrides=[*base, *extra])
        with pytest.raises(ValueError, match=culprit):
            run_eval(bad)


def assert_extract_refuses(args: Sequence[str], cases: Sequence[tuple[Sequence[str], str]], out: Path, capsys) -> None:
    """Each ``(extra, message)``: ``capslight-extract`` on ``args`` plus ``extra``, writing to ``out/bad.h5`` and
    ``out/bad_m.h5``, exits with a usage error whose stderr contains ``message``; no ``bad.h5`` is left behind."""
    import pytest

    from capslight.features.export import main

    for extra, message in cases:
        with pytest.raises(SystemExit):
            main([*args, f"output={out / 'bad.h5'}", f"matches={out / 'bad_m.h5'}", *extra])
        assert message in capsys.readouterr().err
    assert not (out / "bad.h5").exists()
