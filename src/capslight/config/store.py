"""The Hydra side of the config: where the ``conf/`` tree is, and the schema's registration with Hydra's
ConfigStore. The one module of :mod:`capslight.config` that imports Hydra (and OmegaConf); the package loads it
only when one of its names is asked for (:func:`register_configs`, :func:`conf_search_path`, ``MISSING``), so the
schema, the checks and the reference switches stay importable without it.
"""

from __future__ import annotations

import os
from pathlib import Path

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING

from capslight.config.schema import TrainConfig

__all__ = ["conf_search_path", "register_configs", "MISSING"]


def conf_search_path() -> str:
    """Hydra's ``config_path`` for the command-line tools: ``$CAPSLIGHT_CONF``, else the repository's ``conf/`` when
    running from a source checkout (an editable install), else the copy the wheel carries (``capslight/_conf``)."""
    env = os.environ.get("CAPSLIGHT_CONF")
    if env:
        return env
    src = Path(__file__).resolve().parents[3] / "conf"  # src/capslight/config/store.py -> the repository root
    return str(src) if (src / "train.yaml").is_file() else "pkg://capslight._conf"


def register_configs() -> None:
    """Register the schema with Hydra's ConfigStore as ``train_schema`` (idempotent)."""
    cs = ConfigStore.instance()
    cs.store(name="train_schema", node=TrainConfig)
