"""Resuming a run safely: find and read the checkpoint (weights-only, clear errors), refuse a changed config,
never write into another run's folder, and carry the metric history and the best checkpoint so far into the new one.

A resumed run is a new run: its own folder (``paths.output_dir``), with ``resumed_from`` in its ``results.json``
and, in its ``csv/metrics.csv``, the rows of the run it resumes up to the checkpoint's step.
"""

from __future__ import annotations

import csv
import logging
import os
import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from capslight.config import TrainConfig
from capslight.training.levers import INPUT_NORM_SWITCH_KEY

log = logging.getLogger(__name__)

__all__ = ["CheckpointError", "ResumeConfigError", "RunDirError", "resolve_ckpt_path", "load_training_checkpoint",
           "config_differences", "flatten_keys", "key_covered",
           "check_resume_config", "check_run_dir_is_new", "check_sweep_dir_is_new", "RunDirGuard",
           "carry_metric_history",
           "best_before_resume", "best_overall", "check_resume_data", "BEST_BEFORE_RESUME_KEY", "DATA_FINGERPRINT_KEY",
           "DATA_FINGERPRINT_ALLOW", "RESUME_FREE_KEYS", "RUN_OUTPUTS"]

# Keys a resumed run may change without asking: where, how long and in which precision it runs (trainer.precision:
# `auto` resolves per machine, and a run moved to another machine may resume), what it logs and evaluates. Anything
# else (model, loss, data, optimiser, seed, ...) changes what the checkpoint's run was training, so a resume with
# a difference there is refused unless `resume_allow_config_change` lists the key (or a prefix of it).
RESUME_FREE_KEYS = (
    "ckpt_path", "resume_allow_config_change", "init_from", "init_model_from_run", "paths", "task_name", "train",
    "optimized_metric", "logger",
    "evaluation", "trainer.max_steps", "trainer.max_time", "trainer.max_epochs", "trainer.val_check_interval",
    "trainer.precision",
    "trainer.limit_val_batches", "trainer.log_every_n_steps", "trainer.enable_progress_bar",
    "trainer.num_sanity_val_steps", "data.num_workers", "callbacks.save_on_signal", "callbacks.every_n_train_steps",
)
# The key, in every checkpoint a resumed run saves, of the best monitored checkpoint of the runs before it
BEST_BEFORE_RESUME_KEY = "capslight_best_before_resume"
# The key, in every checkpoint, of the fingerprints of the data the run trained on ({split: hash},
# PosePairDataModule.fingerprints); `resume_allow_config_change=[data.fingerprint]` allows a resume on other data.
DATA_FINGERPRINT_KEY = "capslight_data_fingerprint"
DATA_FINGERPRINT_ALLOW = "data.fingerprint"
# What a run writes into its folder; a folder holding any of these belongs to another run.
RUN_OUTPUTS = ("results.json", "results.md", "evaluation.json", "checkpoints", "csv", "tb", "wandb", "figures",
               "learning_curve.png")


class CheckpointError(RuntimeError):
    """A training checkpoint cannot be used; the message names the file."""


class ResumeConfigError(ValueError):
    """The config of a resumed run differs from the checkpoint's; the message names the keys."""


class RunDirError(RuntimeError):
    """The run folder holds another run's outputs."""


def _is_first_process() -> bool:
    """False in the DDP/SLURM worker processes of a run (they share rank 0's folder and must not judge it)."""
    return all(os.environ.get(k, "0") == "0" for k in ("LOCAL_RANK", "NODE_RANK", "RANK", "SLURM_PROCID"))


def resolve_ckpt_path(ckpt_path: str | None, output_dir: Path) -> Path | None:
    """``ckpt_path``: null, a file, or ``last``: the newest ``last.ckpt`` of this run folder or its siblings (the
    other runs of the experiment: ``hydra.run.dir`` puts them side by side)."""
    if ckpt_path is None:
        return None
    if ckpt_path != "last":
        p = Path(ckpt_path)
        if not p.exists():
            raise CheckpointError(f"ckpt_path={ckpt_path}: no such checkpoint file")
        if not p.is_file():
            raise CheckpointError(f"ckpt_path={ckpt_path}: not a file")
        return p
    candidates = [c for c in (output_dir / "checkpoints" / "last.ckpt",
                              *output_dir.parent.glob("*/checkpoints/last.ckpt")) if c.is_file()]
    if not candidates:
        raise CheckpointError(f"ckpt_path=last: no last.ckpt in {output_dir / 'checkpoints'} nor in any sibling "
                              f"run of {output_dir.parent}")
    found = max(candidates, key=lambda p: p.stat().st_mtime)
    log.info("ckpt_path=last: resuming from %s", found)
    return found


def load_training_checkpoint(path: str | Path) -> dict[str, Any]:
    """The checkpoint at ``path``, read weights-only (explicitly: ``TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD`` does not
    override an explicit ``weights_only=True``). Raises :class:`CheckpointError` naming the file when it is empty,
    truncated, not a checkpoint, or holds objects other than tensors and plain containers (a pickle that could
    run code is refused, never executed)."""
    p = Path(path)
    if p.stat().st_size == 0:
        raise CheckpointError(f"ckpt_path={p}: the file is empty (0 bytes): a checkpoint whose write was cut off?")
    try:
        ckpt = torch.load(p, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        raise CheckpointError(f"ckpt_path={p}: refused: not a weights-only checkpoint (it holds objects other "
                              f"than tensors and plain containers, which loading would execute): {e}") from e
    except (EOFError, RuntimeError, zipfile.BadZipFile, OSError, ValueError) as e:
        raise CheckpointError(f"ckpt_path={p}: cannot be read as a checkpoint (truncated or not a torch file): "
                              f"{type(e).__name__}: {e}") from e
    if not isinstance(ckpt, dict) or "state_dict" not in ckpt:
        raise CheckpointError(f"ckpt_path={p}: not a Lightning training checkpoint (no 'state_dict')")
    return ckpt


def flatten_keys(d: Any, prefix: str = "") -> dict[str, Any]:
    """``{"a.b": value}`` for each leaf of the nested dict ``d`` (an empty dict below the top is a leaf)."""
    if isinstance(d, dict):
        out: dict[str, Any] = {}
        for k, v in d.items():
            out.update(flatten_keys(v, f"{prefix}{k}."))
        return out if out or not prefix else {prefix[:-1]: {}}
    return {prefix[:-1]: d}


def key_covered(key: str, prefixes: Any) -> bool:
    """``key`` is one of the dotted ``prefixes`` or lies below one (``data`` covers ``data.root``)."""
    return any(key == p or key.startswith(p + ".") for p in prefixes)


def config_differences(old: dict, new: dict, allowed: Any = (), schema_defaults: dict | None = None) -> list[str]:
    """``key: old -> new`` for each dotted key whose value differs (or exists in one only), except the keys under
    :data:`RESUME_FREE_KEYS` and ``allowed``.

    ``schema_defaults`` (nested, like ``new``): a key absent from ``old`` whose new value is its schema default is
    no difference. A key added to the schema after the checkpoint's run defaults to the behaviour before it (every
    lever is off by default), so the old run trained as if it had been set so; at any other value it is one.
    """
    a, b = flatten_keys(old), flatten_keys(new)
    d = flatten_keys(schema_defaults or {})
    free = (*RESUME_FREE_KEYS, *allowed)
    return [f"{k}: {a.get(k, '<absent>')!r} -> {b.get(k, '<absent>')!r}" for k in sorted(set(a) | set(b))
            if not key_covered(k, free) and a.get(k, "<absent>") != b.get(k, "<absent>")
            and not (k not in a and k in d and b[k] == d[k])]


def _schema_defaults() -> dict:
    """The training schema's defaults, unresolved (an interpolated default never equals a resolved value, so a
    newly added key with one still counts as a change)."""
    return OmegaConf.to_container(OmegaConf.structured(TrainConfig), resolve=False)


def check_resume_config(ckpt: dict[str, Any], cfg: DictConfig, path: Path) -> None:
    """Refuse to resume ``path`` with a config that trains something else than the checkpoint's run."""
    old = (ckpt.get("hyper_parameters") or {}).get("cfg")
    if old is None:
        raise ResumeConfigError(f"ckpt_path={path}: the checkpoint has no stored config (hyper_parameters['cfg']): "
                                "not a capslight training checkpoint")
    new = OmegaConf.to_container(cfg, resolve=True)
    switch = ckpt.get(INPUT_NORM_SWITCH_KEY)
    to = (new.get("curriculum") or {}).get("input_norm_to")
    if switch is not None and to is not None:
        # the checkpoint's run had switched to curriculum.input_norm_to and stores that as its model.input_norm
        new["model"]["input_norm"] = to
    allowed = list(cfg.resume_allow_config_change or [])
    diffs = config_differences(old, new, allowed, schema_defaults=_schema_defaults())
    if diffs:
        raise ResumeConfigError(
            f"ckpt_path={path}: the config differs from the checkpoint's run in {len(diffs)} key(s):\n  "
            + "\n  ".join(diffs)
            + "\nResume with the checkpoint's config, or allow the change explicitly, e.g. "
            f"resume_allow_config_change=[{','.join(d.split(':')[0] for d in diffs)}]")


def check_resume_data(ckpt: dict[str, Any], fingerprints: dict[str, str], cfg: DictConfig, path: Path) -> None:
    """Refuse to resume ``path`` on other data than its run trained on: the same config can read other content
    (``data.root`` rebuilt with another seed or source), and the run would go on with other pairs without a word.

    ``fingerprints``: this run's (``PosePairDataModule.fingerprints``); the checkpoint's are under
    :data:`DATA_FINGERPRINT_KEY`. A checkpoint without them (saved before they were recorded) resumes, with a warning.
    ``resume_allow_config_change`` with ``data.fingerprint`` (or ``data``) allows the change."""
    old = ckpt.get(DATA_FINGERPRINT_KEY)
    if not isinstance(old, dict):
        log.warning("ckpt_path=%s records no data fingerprint: cannot check that data.root=%s holds the data its "
                    "run trained on", path, cfg.data.root)
        return
    diffs = [f"{split}: {old.get(split, '<absent>')} -> {fingerprints.get(split, '<absent>')}"
             for split in sorted(set(old) | set(fingerprints)) if old.get(split) != fingerprints.get(split)]
    if not diffs:
        return
    if key_covered(DATA_FINGERPRINT_ALLOW, list(cfg.resume_allow_config_change or [])):
        log.warning("ckpt_path=%s: resuming on other data than its run's (resume_allow_config_change):\n  %s",
                    path, "\n  ".join(diffs))
        return
    old_root = ((ckpt.get("hyper_parameters") or {}).get("cfg") or {}).get("data", {}).get("root")
    was = f" (the checkpoint's run read data.root={old_root})" if old_root != cfg.data.root else ""
    raise ResumeConfigError(
        f"ckpt_path={path}: data.root={cfg.data.root} does not hold the data the checkpoint's run trained on{was}; "
        "its shards' fingerprints differ (checkpoint -> now):\n  " + "\n  ".join(diffs)
        + "\nResume on the data it trained on (rebuilt with the same command and seed, it has the same "
        f"fingerprints), or allow the change explicitly: resume_allow_config_change=[{DATA_FINGERPRINT_ALLOW}]")


def check_run_dir_is_new(run_dir: Path, ckpt: Path | None, key: str = "paths.output_dir") -> None:
    """``run_dir`` must not hold another run's outputs (a resumed run included: it gets its own folder); ``key``:
    the config key the folder came from, for the message."""
    if not _is_first_process() or not run_dir.is_dir():
        return
    held = [n for n in RUN_OUTPUTS if (run_dir / n).exists() and not ((run_dir / n).is_dir()
                                                                     and not any((run_dir / n).iterdir()))]
    if held:
        what = f"resuming {ckpt} " if ckpt is not None else ""
        raise RunDirError(
            f"{key}={run_dir} already holds a run ({', '.join(held)}); {what}would overwrite it. A run "
            "(a resumed one too) writes into its own folder: leave hydra.run.dir at its default (a new "
            "timestamped folder; ckpt_path=last finds the newest sibling run) or give a new one")


def check_sweep_dir_is_new(sweep_dir: Path, key: str = "hydra.sweep.dir") -> None:
    """``sweep_dir`` must not hold an earlier sweep: its ``multirun.yaml``, or a job folder with a ``.hydra/``
    record or a run's outputs (a new sweep's job of the same number would replace them)."""
    if not sweep_dir.is_dir():
        return
    held = ["multirun.yaml"] if (sweep_dir / "multirun.yaml").exists() else []
    held += sorted(d.name for d in sweep_dir.iterdir() if d.is_dir() and any(
        (d / n).exists() for n in (".hydra", *RUN_OUTPUTS)))
    if held:
        shown = ", ".join(held[:6]) + (f" and {len(held) - 6} more" if len(held) > 6 else "")
        raise RunDirError(
            f"{key}={sweep_dir} already holds a sweep ({shown}); a new sweep would overwrite its jobs' records and "
            "outputs. Leave hydra.sweep.dir at its default (a new timestamped folder) or give a new one")


class RunDirGuard(Callback):
    """Hydra callback: refuse a ``hydra.run.dir`` that holds another run before Hydra's job starts.

    Hydra writes ``.hydra/{config,hydra,overrides}.yaml`` and opens the job's log file in the run folder before it
    calls the task function, so :func:`check_run_dir_is_new` inside ``train()`` would refuse the run only after its
    record of another config had replaced the old run's. ``on_run_start`` comes before any of that; ``train()``
    still checks ``paths.output_dir`` (which may be set apart from ``hydra.run.dir``).

    The refusal leaves as ``SystemExit`` (status 1, the :class:`RunDirError` message on stderr): Hydra turns an
    ``Exception`` raised by a callback into a warning and starts the job anyway.
    """

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        """A multirun's jobs get their folders under ``hydra.sweep.dir`` one by one, each after Hydra has written
        its ``.hydra/`` record there, so a sweep folder that holds an earlier sweep is refused before any job."""
        sweep_dir = OmegaConf.select(config, "hydra.sweep.dir")
        if sweep_dir is None or not _is_first_process():
            return
        try:
            check_sweep_dir_is_new(Path(str(sweep_dir)))
        except RunDirError as e:
            raise SystemExit(f"{type(e).__name__}: {e}") from e

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        run_dir = OmegaConf.select(config, "hydra.run.dir")
        if run_dir is None:
            return
        ckpt = OmegaConf.select(config, "ckpt_path")
        try:
            check_run_dir_is_new(Path(str(run_dir)), Path(ckpt) if ckpt else None, key="hydra.run.dir")
        except RunDirError as e:
            raise SystemExit(f"{type(e).__name__}: {e}") from e


def carry_metric_history(ckpt: Path, step: int, loggers: list[Any]) -> int:
    """Start the CSV logger's ``metrics.csv`` with the rows of the checkpoint's run up to ``step``; returns the
    number of rows carried (0 when the old run has no CSV metrics)."""
    old = ckpt.parent.parent / "csv" / "metrics.csv" if ckpt.parent.name == "checkpoints" else None
    csv_loggers = [lg for lg in loggers if type(lg).__name__ == "CSVLogger"]
    if old is None or not old.is_file() or not csv_loggers:
        return 0
    with open(old, newline="") as f:
        reader = csv.DictReader(f)
        header = sorted(reader.fieldnames or [])  # Lightning's writer keeps its header sorted
        rows = [r for r in reader if r.get("step", "") != "" and int(float(r["step"])) < step]
    for lg in csv_loggers:
        writer = lg.experiment  # creating it removes a stale metrics.csv: seed the file after
        Path(writer.log_dir).mkdir(parents=True, exist_ok=True)
        with open(writer.metrics_file_path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=header)
            w.writeheader()
            w.writerows(rows)
        writer.metrics_keys = list(header)  # new keys extend this header instead of replacing it
    log.info("carried %d metric rows (steps < %d) from %s", len(rows), step, old)
    return len(rows)


def _better(a: float, b: float, mode: str) -> bool:
    """``a`` strictly better than ``b`` under the checkpoint monitor's ``mode`` (``min`` | ``max``)."""
    return a < b if mode == "min" else a > b


def best_before_resume(ckpt: dict[str, Any], monitor: str, mode: str) -> list[dict[str, Any]]:
    """The best checkpoints by ``monitor`` of the run that saved ``ckpt`` and of the runs it resumed, best first,
    each ``{"score", "path", "monitor"}`` (empty when they validated nothing).

    Why: Lightning's ``ModelCheckpoint`` restores its best score only when the resumed run writes into the same
    folder, and a resumed run here always has its own (:func:`check_run_dir_is_new`), so without this the run's
    best (and the checkpoint its evaluation scores) would be the best since the resume. Read from the checkpoint's
    ``ModelCheckpoint`` state for ``monitor`` and from :data:`BEST_BEFORE_RESUME_KEY` (what earlier resumes
    carried: one best per earlier run, so that a best whose file is gone still leaves the next one)."""
    found = []
    for cand in ckpt.get(BEST_BEFORE_RESUME_KEY) or []:
        if isinstance(cand, dict) and cand.get("monitor") == monitor and cand.get("path"):
            found.append({"score": float(cand["score"]), "path": str(cand["path"]), "monitor": monitor})
    for key, state in (ckpt.get("callbacks") or {}).items():
        if not (key.startswith("ModelCheckpoint") and isinstance(state, dict) and state.get("monitor") == monitor):
            continue
        score, path = state.get("best_model_score"), state.get("best_model_path")
        if score is not None and path:
            found.append({"score": float(score), "path": str(path), "monitor": monitor})
    unique = list({c["path"]: c for c in found}.values())
    return sorted(unique, key=lambda c: c["score"], reverse=mode != "min")


def best_overall(segment_path: str | None, segment_score: float | None, before: list[dict[str, Any]],
                 mode: str) -> tuple[str | None, str | None]:
    """The run's best checkpoint: the best since the resume (``segment_*``, Lightning's) unless one from before it
    (``before``, :func:`best_before_resume`, best first) is strictly better and still on disk. Returns ``(path,
    note)``; the note (None when the segment's best stands and nothing better is gone) says which and why, and is
    logged here (a warning when a better checkpoint is gone)."""
    gone = []
    for cand in before:
        if segment_score is not None and not _better(cand["score"], float(segment_score), mode):
            break  # nothing before the resume beats the segment's best
        if Path(cand["path"]).is_file():
            note = f"the best checkpoint is from before the resume ({_describe(cand)})"
            if gone:
                note += f"; better ones are no longer on disk: {', '.join(map(_describe, gone))}"
            (log.warning if gone else log.info)(note)
            return cand["path"], note
        gone.append(cand)
    if not gone:
        return segment_path, None
    note = (f"better checkpoints from before the resume are no longer on disk ({', '.join(map(_describe, gone))}): "
            "the best since the resume is used")
    log.warning(note)
    return segment_path, note


def _describe(cand: dict[str, Any]) -> str:
    return f"{cand['path']}, {cand['monitor']}={float(cand['score']):.4g}"
