"""The loggers and callbacks of a run, each built from its config in one place (two small registries), and the
schema dataclass of a config section (:func:`schema_section`: what the models and losses are built from)."""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

# LOGGER_SETS: `logger.name` -> the loggers it makes (one list, validate() checks it)
from capslight.config import LOGGER_SETS, TrainConfig

__all__ = ["LOGGERS", "LOGGER_SETS", "CALLBACKS", "build_loggers", "build_callbacks", "schema_section"]

log = logging.getLogger(__name__)


def schema_section(key: str, node: Any) -> Any:
    """``cfg.<key>`` (a DictConfig or a mapping) as the schema's dataclass of that section (``model``:
    :class:`~capslight.config.schema.ModelConfig`, ``supervision``: ``SupervisionConfig``, ...): the boundary where
    a composed config becomes what the models and losses take, so that they never see OmegaConf. Types are checked
    as at compose time; a key the node lacks takes :class:`~capslight.config.schema.TrainConfig`'s default."""
    return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(TrainConfig)[key], node))


def _run_name(cfg: DictConfig) -> str:
    return f"{cfg.experiment_name}-{cfg.supervision.name}-{cfg.ablation.name}-s{cfg.seed}"


def _wandb(cfg: DictConfig, run_dir: Path, resumed_from: Path | None):
    from lightning.pytorch.loggers import WandbLogger

    lc = cfg.logger
    # A resumed run continues the W&B run of the checkpoint's run (same id), from its own folder.
    old = resumed_from.parent.parent / "wandb_id.txt" if resumed_from is not None else None
    run_id = old.read_text().strip() if old is not None and old.is_file() else None
    wl = WandbLogger(project=lc.project, name=_run_name(cfg), save_dir=str(run_dir), offline=lc.offline,
                     group=lc.group, tags=list(lc.tags) or None, id=run_id, resume="allow" if run_id else None)
    (run_dir / "wandb_id.txt").write_text(wl.experiment.id)
    return wl


def _csv(cfg: DictConfig, run_dir: Path, resumed_from: Path | None):
    from lightning.pytorch.loggers import CSVLogger

    return CSVLogger(save_dir=str(run_dir), name="csv", version="")


def _tensorboard(cfg: DictConfig, run_dir: Path, resumed_from: Path | None):
    from lightning.pytorch.loggers import TensorBoardLogger

    return TensorBoardLogger(save_dir=str(run_dir), name="tb", version="")


LOGGERS: dict[str, Callable[[DictConfig, Path, Path | None], Any]] = {
    "wandb": _wandb, "csv": _csv, "tensorboard": _tensorboard}


def build_loggers(cfg: DictConfig, run_dir: Path, resumed_from: Path | None = None) -> list[Any]:
    """The loggers of ``cfg.logger.name``, each with the resolved config as hyper-parameters."""
    loggers = [LOGGERS[n](cfg, run_dir, resumed_from) for n in LOGGER_SETS[cfg.logger.name]]
    for lg in loggers:
        lg.log_hyperparams(OmegaConf.to_container(cfg, resolve=True))
    return loggers


def _checkpoint(cfg: DictConfig, run_dir: Path):
    from capslight.training.callbacks import BestCheckpoint

    cc = cfg.callbacks
    return BestCheckpoint(dirpath=run_dir / "checkpoints", filename="best-{step}", monitor=cc.checkpoint_monitor,
                           mode=cc.checkpoint_mode, save_last=cc.save_last, save_top_k=cc.save_top_k,
                           every_n_train_steps=cc.every_n_train_steps, auto_insert_metric_name=False)


def _final_checkpoint(cfg: DictConfig, run_dir: Path):
    from capslight.training.callbacks import FinalCheckpoint

    return FinalCheckpoint(run_dir / "checkpoints")


def _figures(cfg: DictConfig, run_dir: Path):
    from capslight.training.callbacks import CorrespondenceFigures

    return CorrespondenceFigures(run_dir / "figures", cfg.logger.figure_every_n_steps)


def _bad_samples(cfg: DictConfig, run_dir: Path):
    from capslight.training.callbacks import BadSampleMonitor

    return BadSampleMonitor()


def _signal(cfg: DictConfig, run_dir: Path):
    from capslight.training.callbacks import SignalCheckpoint

    return SignalCheckpoint(run_dir / "checkpoints")


def _lr_monitor(cfg: DictConfig, run_dir: Path):
    from lightning.pytorch.callbacks import LearningRateMonitor

    return LearningRateMonitor(logging_interval="step")


def _learning_curve(cfg: DictConfig, run_dir: Path):
    import glob

    from capslight.training.curve import LearningCurve

    e = cfg.evaluation
    return LearningCurve(sorted(glob.glob(e.curve_shards or cfg.data.val_shards)), run_dir / "learning_curve.png",
                         e.curve_every_n_steps, num_pairs=e.curve_pairs, num_keypoints=e.curve_num_keypoints,
                         title=f"{cfg.experiment_name}: {cfg.supervision.name}, {cfg.ablation.name}, seed {cfg.seed}")


def _curve_enabled(cfg: DictConfig) -> bool:
    import glob

    if cfg.evaluation.curve_every_n_steps == 0 or cfg.trainer.fast_dev_run or not cfg.train:
        return False
    if not glob.glob(cfg.data.val_shards):
        log.warning("no val shards match data.val_shards=%s: no learning curve", cfg.data.val_shards)
        return False
    return True


def _always(cfg: DictConfig) -> bool:
    return True


# (build, enabled): the callbacks of a run, in this order.
CALLBACKS: dict[str, tuple[Callable[[DictConfig, Path], Any], Callable[[DictConfig], bool]]] = {
    "checkpoint": (_checkpoint, _always),
    # before final_checkpoint: the curve's last point is in last.ckpt
    "learning_curve": (_learning_curve, _curve_enabled),
    # last.ckpt = the state at the end of fit (ModelCheckpoint's save_last writes it only with a new best)
    "final_checkpoint": (_final_checkpoint, lambda cfg: cfg.callbacks.save_last),
    "figures": (_figures, _always),
    "bad_samples": (_bad_samples, _always),
    "signal": (_signal, lambda cfg: cfg.callbacks.save_on_signal),  # SIGTERM/SIGINT: save, stop, exit 128+sig
    "lr_monitor": (_lr_monitor, lambda cfg: cfg.logger.name != "none"),
}


def build_callbacks(cfg: DictConfig, run_dir: Path) -> list[Any]:
    return [build(cfg, run_dir) for build, enabled in CALLBACKS.values() if enabled(cfg)]
