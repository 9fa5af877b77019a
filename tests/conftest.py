"""Shared pytest fixtures. Module-specific fixtures live in the test modules that use them."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
# The shared research-use data sets (never copied into the repo): ../shared/data from the project root.
SHARED_DATA = Path(os.environ.get("CAPSLIGHT_SHARED_DATA", REPO_ROOT.parent / "shared" / "data")).resolve()
CONF_DIR = REPO_ROOT / "conf"

os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("WANDB_SILENT", "true")
os.environ.setdefault("HYDRA_FULL_ERROR", "1")


def flat_config(cfg) -> dict:
    """A composed config as ``{"a.b.c": value}`` (resolved), for comparing two compositions key by key."""
    from omegaconf import OmegaConf

    out = {}

    def walk(node, prefix):
        for k, v in node.items():
            if isinstance(v, dict):
                walk(v, f"{prefix}{k}.")
            else:
                out[f"{prefix}{k}"] = v
    walk(OmegaConf.to_container(cfg, resolve=True), "")
    return out


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Path of ../shared/data; skips the test, naming the path, when it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared data not found at {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture(autouse=True)
def _seed_everything():
    import random

    import numpy as np
    import torch

    random.seed(0)
    np.random.seed(0)
    torch.manual_seed(0)
    yield


@pytest.fixture(scope="session")
def tiny_synth(tmp_path_factory) -> Path:
    """A tiny embedded dataset (8 pairs per split, 240x320): a folder with train/ val/ test/ shards and .complete."""
    from capslight.data.synth import build_synth_dataset

    out = tmp_path_factory.mktemp("tiny_synth")
    build_synth_dataset(out, seed=0, splits={"train": 8, "val": 8, "test": 8}, progress=False)
    return out


def break_shard(path: Path, image: int, garbage: bytes, nan_pose_at: tuple[int, int, int]) -> None:
    """Corrupt a shard in place: undecodable bytes for ``image``, a NaN in ``images/T_w2c[nan_pose_at]``."""
    import h5py
    import numpy as np

    with h5py.File(path, "a") as f:
        del f[f"encoded/{image:06d}"]
        f["encoded"].create_dataset(f"{image:06d}", data=np.frombuffer(garbage, np.uint8))
        T = f["images/T_w2c"][()]
        T[nan_pose_at] = np.nan
        f["images/T_w2c"][...] = T


# The suite writes checkpoints and shards under pytest's temp folder (a few hundred MB at a time, with passed tests'
# folders removed as they end). A full disk would otherwise surface minutes in as an OSError in whichever test was
# writing; check it once, up front, and name the folder.
MIN_FREE_TEMP_BYTES = 2 * 1024**3


def pytest_sessionstart(session):
    import shutil
    import tempfile

    basetemp = session.config.option.basetemp  # --basetemp: the folder the suite writes to instead
    root = Path(basetemp or os.environ.get("PYTEST_DEBUG_TEMPROOT") or tempfile.gettempdir()).absolute()
    while not root.exists():  # --basetemp may name a folder pytest has yet to create
        root = root.parent
    free = shutil.disk_usage(root).free
    if free < MIN_FREE_TEMP_BYTES:
        pytest.exit(
            f"only {free / 1024**3:.1f} GiB free under {root} (pytest's temp folder, or its --basetemp); the suite "
            f"needs about {MIN_FREE_TEMP_BYTES / 1024**3:.0f} GiB. Free some space, or point TMPDIR or --basetemp "
            "elsewhere.",
            returncode=3,
        )
