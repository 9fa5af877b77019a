"""The offline W&B run reader, on a real offline run written by wandb itself."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest


@pytest.fixture(scope="module")
def offline_run(tmp_path_factory) -> Path:
    import wandb

    root = tmp_path_factory.mktemp("wandb_run")
    run = wandb.init(mode="offline", dir=str(root), project="capslight-test", config={"lr": 1e-4, "net": {"d": 128}},
                     settings=wandb.Settings(silent=True, console="off"))
    # Enough payload that records cross W&B's 32 KiB block boundaries (and so get split into FIRST/MIDDLE/LAST).
    for step in range(40):
        run.log({"train/total": 1.0 / (step + 1), "blob": "x" * 3000}, step=step)
    run.finish()
    (path,) = (root / "wandb").glob("offline-run-*")
    return path


def _copy_with(run_dir: Path, dst: Path, data: bytes) -> Path:
    out = dst / run_dir.name
    out.mkdir()
    (wandb_file,) = run_dir.glob("run-*.wandb")
    (out / wandb_file.name).write_bytes(data)
    return out


def test_reads_history_config_and_exit(offline_run):
    from tests.helpers.wandb_offline import read_offline_run

    run = read_offline_run(offline_run, wait_s=60)
    assert run["finished"]
    totals = [row["train/total"] for row in run["history"] if "train/total" in row]
    assert totals == pytest.approx([1.0 / (s + 1) for s in range(40)])
    assert run["config"]["lr"] == 1e-4 and run["config"]["net"] == {"d": 128}


def test_a_file_cut_anywhere_reads_as_unfinished_never_raises(offline_run, tmp_path):
    """A reader racing W&B's writer sees a file cut at an arbitrary byte: it must return a prefix, not misparse."""
    from tests.helpers.wandb_offline import read_offline_run

    (wandb_file,) = offline_run.glob("run-*.wandb")
    data = wandb_file.read_bytes()
    full = read_offline_run(offline_run)["history"]
    assert len(data) > 2 * 32 * 1024, "the fixture should span several blocks"
    for i, cut in enumerate(list(range(7, len(data), 997)) + [len(data) - 1, 32 * 1024 + 3]):
        d = tmp_path / str(i)
        d.mkdir()
        run = read_offline_run(_copy_with(offline_run, d, data[:cut]))
        assert not run["finished"], cut
        assert run["history"] == full[: len(run["history"])], cut
        shutil.rmtree(d)


def test_corruption_inside_the_file_names_the_byte(offline_run, tmp_path):
    from tests.helpers.wandb_offline import read_offline_run

    (wandb_file,) = offline_run.glob("run-*.wandb")
    data = bytearray(wandb_file.read_bytes())
    data[7 + 7 + 5] ^= 0xFF  # inside the first chunk's payload: file header (7) + chunk header (7) + 5
    with pytest.raises(ValueError, match=r"corrupt W&B record at byte 7 "):
        read_offline_run(_copy_with(offline_run, tmp_path, bytes(data)))


def test_not_a_wandb_file(tmp_path):
    from tests.helpers.wandb_offline import read_offline_run

    (tmp_path / "run-x.wandb").write_bytes(b"hello world, not a run")
    with pytest.raises(ValueError, match="not a W&B run file"):
        read_offline_run(tmp_path)
