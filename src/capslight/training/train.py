"""``capslight-train``: a plain :func:`train` behind a thin ``@hydra.main``.

    capslight-train                                   # the default (embedded dataset, CPU-sized)
    capslight-train supervision=gt_l2 ablation=no_c2f # swap supervision / ablation by config
    capslight-train experiment=caps_paper             # the paper's settings (ResNet-50, MegaDepth, GPU)
    capslight-train ckpt_path=last hydra.run.dir=...  # resume a run
    capslight-train -m experiment=ablate              # the ablation sweep (make ablate)
"""

from __future__ import annotations

import json
import logging
import os
import time
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from capslight.config import register_configs, validate

log = logging.getLogger(__name__)
CONF_DIR = Path(os.environ.get("CAPSLIGHT_CONF", Path(__file__).resolve().parents[3] / "conf"))

register_configs()


def _resolve_ckpt(cfg: DictConfig, output_dir: Path) -> tuple[str | None, Path]:
    """``ckpt_path``: null, a file, or ``last``: this run directory's last.ckpt, else the newest sibling run's.

    Returns the checkpoint and the directory the run writes to (a resumed run keeps writing to its own folder).
    """
    ck = cfg.ckpt_path
    if ck is None:
        return None, output_dir
    if ck != "last":
        p = Path(ck)
        if not p.is_file():
            raise FileNotFoundError(f"ckpt_path={ck}: no such checkpoint file")
        return str(p), p.parent.parent if p.parent.name == "checkpoints" else output_dir
    own = output_dir / "checkpoints" / "last.ckpt"
    if own.is_file():
        return str(own), output_dir
    candidates = sorted(output_dir.parent.glob("*/checkpoints/last.ckpt"), key=lambda p: p.stat().st_mtime)
    if not candidates:
        raise FileNotFoundError(
            f"ckpt_path=last: no last.ckpt in {own.parent} nor in any sibling run of {output_dir.parent}")
    found = candidates[-1]
    log.info("resuming from %s", found)
    return str(found), found.parent.parent


def _make_loggers(cfg: DictConfig, run_dir: Path, resuming: bool):
    from lightning.pytorch.loggers import CSVLogger, TensorBoardLogger, WandbLogger

    lc = cfg.logger
    name = f"{cfg.experiment_name}-{cfg.supervision.name}-{cfg.ablation.name}-s{cfg.seed}"
    loggers: list[Any] = []
    if lc.name == "wandb":
        id_file = run_dir / "wandb_id.txt"
        run_id = id_file.read_text().strip() if (resuming and id_file.is_file()) else None
        wl = WandbLogger(project=lc.project, name=name, save_dir=str(run_dir), offline=lc.offline, group=lc.group,
                         tags=list(lc.tags) or None, id=run_id, resume="allow" if run_id else None)
        id_file.write_text(wl.experiment.id)
        loggers.append(wl)
    elif lc.name == "tensorboard":
        loggers.append(TensorBoardLogger(save_dir=str(run_dir), name="tb", version=""))
    if lc.name in ("csv", "wandb", "tensorboard"):
        # A CSV copy of every metric always, so results never depend on a dashboard.
        loggers.append(CSVLogger(save_dir=str(run_dir), name="csv", version=""))
    for lg in loggers:
        lg.log_hyperparams(OmegaConf.to_container(cfg, resolve=True))
    return loggers


def _make_callbacks(cfg: DictConfig, run_dir: Path):
    from lightning.pytorch.callbacks import LearningRateMonitor, ModelCheckpoint

    from capslight.training.callbacks import BadSampleMonitor, CorrespondenceFigures, SignalCheckpoint

    cc = cfg.callbacks
    ckpt_dir = run_dir / "checkpoints"
    cbs: list[Any] = [
        ModelCheckpoint(dirpath=ckpt_dir, filename="best-{step}", monitor=cc.checkpoint_monitor,
                        mode=cc.checkpoint_mode, save_last=cc.save_last, save_top_k=cc.save_top_k,
                        every_n_train_steps=cc.every_n_train_steps, auto_insert_metric_name=False),
        CorrespondenceFigures(run_dir / "figures", cfg.logger.figure_every_n_steps),
        BadSampleMonitor(),
    ]
    if cc.save_on_signal:
        cbs.append(SignalCheckpoint(ckpt_dir))
    if cfg.logger.name != "none":
        cbs.append(LearningRateMonitor(logging_interval="step"))
    return cbs


def train(cfg: DictConfig) -> dict[str, Any]:
    """Train (and, unless disabled, evaluate) one configuration. Returns the metrics; writes ``results.json``."""
    import lightning as L

    from capslight.data.datamodule import PosePairDataModule
    from capslight.training.init_from import apply_init_from
    from capslight.training.module import CAPSModule

    validate(cfg)  # before any data is read
    output_dir = Path(cfg.paths.output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    ckpt, run_dir = _resolve_ckpt(cfg, output_dir)
    L.seed_everything(cfg.seed, workers=True)

    datamodule = PosePairDataModule(cfg.data, seed=cfg.seed)
    module = CAPSModule(cfg)
    apply_init_from(cfg, module.net, resuming=ckpt is not None)  # fine-tuning: weights only, fresh optimizer
    loggers = _make_loggers(cfg, run_dir, resuming=ckpt is not None) if cfg.logger.name != "none" else False
    t = cfg.trainer
    trainer = L.Trainer(
        accelerator=t.accelerator, devices=t.devices, num_nodes=t.num_nodes, strategy=t.strategy,
        precision=t.precision, max_steps=t.max_steps, max_epochs=t.max_epochs,
        val_check_interval=t.val_check_interval, check_val_every_n_epoch=t.check_val_every_n_epoch,
        limit_val_batches=t.limit_val_batches, limit_train_batches=t.limit_train_batches,
        log_every_n_steps=t.log_every_n_steps, gradient_clip_val=t.gradient_clip_val,
        accumulate_grad_batches=t.accumulate_grad_batches, deterministic=t.deterministic,
        fast_dev_run=t.fast_dev_run, enable_progress_bar=t.enable_progress_bar,
        num_sanity_val_steps=t.num_sanity_val_steps, default_root_dir=str(run_dir),
        logger=loggers, callbacks=_make_callbacks(cfg, run_dir),
        use_distributed_sampler=False,  # the train sampler shards across ranks itself (resumable order)
    )
    results: dict[str, Any] = {"run_dir": str(run_dir), "config": OmegaConf.to_container(cfg, resolve=True)}
    t0 = time.time()
    if cfg.train:
        trainer.fit(module, datamodule=datamodule, ckpt_path=ckpt)
    results["train_seconds"] = round(time.time() - t0, 1)
    results["global_step"] = int(trainer.global_step)
    results["train_metrics"] = {k: float(v) for k, v in trainer.callback_metrics.items() if v.numel() == 1}
    results["nonfinite_steps"] = module.nonfinite_total

    best = None
    for cb in trainer.checkpoint_callbacks:
        best = getattr(cb, "best_model_path", None) or getattr(cb, "last_model_path", None) or best
    results["best_checkpoint"] = best or None

    if cfg.evaluation.enabled and trainer.is_global_zero and not cfg.trainer.fast_dev_run:
        from capslight.training.evaluate import evaluate_after_training

        ev = evaluate_after_training(cfg, module, best, run_dir)
        results["evaluation"] = ev
        for lg in trainer.loggers:
            if type(lg).__name__ == "WandbLogger":
                lg.log_metrics({f"test/{k}": v for k, v in ev.get("flat", {}).items()}, step=trainer.global_step)

    if trainer.is_global_zero:
        (run_dir / "results.json").write_text(json.dumps(results, indent=2, default=str))
        _say_where(run_dir, results)
    for lg in trainer.loggers or []:
        if type(lg).__name__ == "WandbLogger":
            import wandb

            wandb.finish()  # each (multirun) job is its own W&B run
    return results


def _say_where(run_dir: Path, results: dict[str, Any]) -> None:
    lines = [f"\n[capslight] run directory: {run_dir}"]
    if results.get("best_checkpoint"):
        lines.append(f"[capslight] checkpoint:    {results['best_checkpoint']}")
    lines.append(f"[capslight] results:       {run_dir / 'results.json'}")
    if (run_dir / "results.md").exists():
        lines.append(f"[capslight] table:         {run_dir / 'results.md'}")
    if (run_dir / "figures").exists():
        lines.append(f"[capslight] figures:       {run_dir / 'figures'}")
    if (run_dir / "wandb").exists():
        lines.append(f"[capslight] W&B (offline): {run_dir / 'wandb'}  "
                     f"(upload with `wandb sync {run_dir}/wandb/offline-run-*`)")
    if (run_dir / "csv").exists():
        lines.append(f"[capslight] metrics CSV:   {run_dir / 'csv' / 'metrics.csv'}")
    print("\n".join(lines), flush=True)


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="train")
def _hydra_main(cfg: DictConfig) -> float | None:
    results = train(cfg)
    ev = results.get("evaluation", {}).get("flat", {})
    # The value a Hydra sweeper would optimise: CAPS MMA@3px on the test split when evaluated.
    return ev.get("caps/mma@3")


def main() -> None:
    _hydra_main()


if __name__ == "__main__":
    main()
