"""``capslight-train``: a plain :func:`train` behind a thin ``@hydra.main``.

    capslight-train                                   # the default (embedded dataset, CPU-sized)
    capslight-train supervision=gt_l2 ablation=no_c2f # swap supervision / ablation by config
    capslight-train experiment=caps_paper             # the paper's settings (ResNet-50, MegaDepth, GPU)
    capslight-train ckpt_path=last                    # resume the newest run of this experiment, in a new folder
    capslight-train -m experiment=ablate              # the ablation sweep (make ablate)

Exit status: 0 when the run finished; after SIGTERM 143 and after SIGINT 130 (128 + the signal: SLURM's
``--requeue`` convention), with ``last.ckpt`` saved and ``results.json`` marked ``"partial": true``.
"""

from __future__ import annotations

import json
import logging
import signal
import time
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from capslight.config import conf_search_path, register_configs, validate
from capslight.training.builders import build_callbacks, build_loggers
from capslight.training.callbacks import time_budget
from capslight.training.precision import isa_cap_without_bf16, resolve_precision
from capslight.training.resume import (
    best_before_resume,
    best_overall,
    carry_metric_history,
    check_resume_config,
    check_resume_data,
    check_run_dir_is_new,
    load_training_checkpoint,
    resolve_ckpt_path,
)

log = logging.getLogger(__name__)

register_configs()


def train(cfg: DictConfig) -> dict[str, Any]:
    """Train (and, unless disabled, evaluate) one configuration. Returns the metrics; writes ``results.json``.

    Everything the run writes goes to ``paths.output_dir``, which must not hold another run's outputs; a resumed
    run (``ckpt_path``) gets its own folder too, starts with the metric history of the run it resumes and records
    ``resumed_from``.
    """
    import lightning as L
    import torch

    from capslight.data.datamodule import PosePairDataModule
    from capslight.training.init_from import adopt_checkpoint_model, apply_init_from, read_init_checkpoint
    from capslight.training.module import CAPSModule

    validate(cfg)  # before any data is read
    run_dir = Path(cfg.paths.output_dir)
    ckpt = resolve_ckpt_path(cfg.ckpt_path, run_dir)
    stored = None
    if ckpt is not None:
        stored = load_training_checkpoint(ckpt)  # weights-only; names the file when it cannot be read
        check_resume_config(stored, cfg, ckpt)
    check_run_dir_is_new(run_dir, ckpt)
    init = None
    if cfg.init_from is not None and ckpt is None:  # fine-tuning: the checkpoint's network, a fresh optimizer
        init = read_init_checkpoint(cfg.init_from)
        if adopt_checkpoint_model(cfg, init, cfg.init_from):
            validate(cfg)
    L.seed_everything(cfg.seed, workers=True)

    module = CAPSModule(cfg)
    module.check_monitor(cfg.callbacks.checkpoint_monitor)  # a misspelt monitor fails now, not at validation
    apply_init_from(cfg, module.net, resuming=ckpt is not None, ckpt=init)
    datamodule = PosePairDataModule(cfg.data, seed=cfg.seed)
    data_fingerprints = None
    if cfg.train:  # the data's identity, before anything is written: a resume on other content is refused
        datamodule.setup("fit")
        data_fingerprints = datamodule.fingerprints()
        if stored is not None:
            check_resume_data(stored, data_fingerprints, cfg, ckpt)
    run_dir.mkdir(parents=True, exist_ok=True)
    loggers = build_loggers(cfg, run_dir, resumed_from=ckpt)
    if ckpt is not None:
        carry_metric_history(ckpt, int(stored.get("global_step", 0)), loggers)
    callbacks = build_callbacks(cfg, run_dir)
    monitor, mode = cfg.callbacks.checkpoint_monitor, cfg.callbacks.checkpoint_mode
    before = best_before_resume(stored, monitor, mode) if stored is not None else []
    if before:
        from capslight.training.callbacks import CarryBestBeforeResume

        callbacks.append(CarryBestBeforeResume(before))
    if data_fingerprints is not None:
        from capslight.training.callbacks import RecordDataFingerprint

        callbacks.append(RecordDataFingerprint(data_fingerprints))
    trainer_kwargs = OmegaConf.to_container(cfg.trainer, resolve=True)
    trainer_kwargs["precision"], why = resolve_precision(trainer_kwargs["precision"], trainer_kwargs["accelerator"])
    log.info("precision %s (%s)", trainer_kwargs["precision"], why)
    trainer = L.Trainer(
        **trainer_kwargs,
        default_root_dir=str(run_dir), logger=loggers or False, callbacks=callbacks,
        use_distributed_sampler=False,  # the train sampler shards across ranks itself (resumable order)
    )
    results: dict[str, Any] = {"run_dir": str(run_dir), "resumed_from": str(ckpt) if ckpt else None,
                               # the step this process started at: train_seconds covers global_step - start_step
                               "start_step": int(stored.get("global_step", 0)) if stored is not None else 0,
                               "precision": trainer_kwargs["precision"],
                               # why auto chose it, and the instruction sets the CPU kernels ran at: fp32 digits
                               # differ between capabilities, and a capped process stands in for another CPU
                               "precision_reason": why, "cpu_capability": torch.backends.cpu.get_cpu_capability(),
                               "cpu_isa_cap": isa_cap_without_bf16(),
                               "config": OmegaConf.to_container(cfg, resolve=True)}
    t0 = time.time()
    if cfg.train:
        from lightning.pytorch.utilities.exceptions import SIGTERMException

        try:
            # weights_only explicitly: TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD cannot turn a resume into running a pickle
            trainer.fit(module, datamodule=datamodule, ckpt_path=str(ckpt) if ckpt else None, weights_only=True)
        except SIGTERMException:  # Lightning's SIGTERM exit (a SystemExit with status 0): a partial run here
            if not any(getattr(cb, "received", None) for cb in callbacks):
                raise
    results["train_seconds"] = round(time.time() - t0, 1)
    results["global_step"] = int(trainer.global_step)
    signum = next((cb.received for cb in callbacks if getattr(cb, "received", None) is not None), None)
    max_steps = int(cfg.trainer.max_steps)
    short = max_steps > 0 and trainer.global_step < max_steps
    # The recipe's time budget ended it (trainer.max_time, Lightning's Timer): a finished run of fewer steps, not a
    # pre-empted one; it is evaluated like any other and says so.
    out_of_time = bool(cfg.train) and signum is None and short and _timer_ran_out(trainer)
    results["stopped_by"] = signal.Signals(signum).name if signum else ("max_time" if out_of_time else None)
    results["max_time"] = cfg.trainer.max_time
    results["partial"] = bool(cfg.train) and not cfg.trainer.fast_dev_run and (
        signum is not None or (short and not out_of_time))
    results["train_metrics"] = {k: float(v) for k, v in trainer.callback_metrics.items() if v.numel() == 1}
    results["data"] = datamodule.summary()  # the shards this run read, e.g. a pooled training set's parts
    results["data_fingerprint"] = data_fingerprints  # their content (resume.check_resume_data)
    results["nonfinite_steps"] = module.nonfinite_total
    if module.input_norm_switch is not None:  # curriculum.input_norm_to: the step the input switched at
        results["input_norm_switch"] = module.input_norm_switch
    if module.image_size_switch is not None:  # curriculum.image_size_start: the step the images grew at
        results["image_size_switch"] = module.image_size_switch
    best, score = None, None
    for cb in trainer.checkpoint_callbacks:
        # only a checkpoint the monitor chose is a best one (a run that never validated has none)
        if getattr(cb, "monitor", None) == monitor and getattr(cb, "best_model_score", None) is not None:
            best, score = getattr(cb, "best_model_path", None) or None, float(cb.best_model_score)
    # a resumed run's best is over its whole history, not only since the resume (resume.best_before_resume)
    best, note = best_overall(best, score, before, mode)
    results["best_checkpoint"] = best or None
    last = run_dir / "checkpoints" / "last.ckpt"
    results["last_checkpoint"] = str(last) if last.is_file() else None
    if not best and cfg.train and not cfg.trainer.fast_dev_run:
        note = "; ".join(filter(None, [note, f"no best checkpoint: {monitor} was never logged (no validation ran)"
                                       + (", the last checkpoint stands in for it" if last.is_file() else "")]))
        log.warning(note)
    if note:
        results["best_checkpoint_note"] = note
    # what the post-training evaluation scores (evaluation.checkpoint, the last one when there is no best); None:
    # the weights in memory, the final ones
    evaluated = (best if cfg.evaluation.checkpoint == "best" else None) or results["last_checkpoint"]
    curve = next((cb for cb in callbacks if type(cb).__name__ == "LearningCurve"), None)
    if curve is not None and curve.points:
        results["learning_curve"] = {"png": str(curve.out_png), "sift": curve.sift, "points": curve.points,
                                     "seconds": round(curve.seconds, 1)}
    module.use_ema_weights()  # with optim.ema_decay: the EMA is the model evaluated (CAPSModule's docstring)

    # A run stopped by a signal is being pre-empted: save what it has and leave quickly (no evaluation).
    if cfg.evaluation.enabled and trainer.is_global_zero and not cfg.trainer.fast_dev_run and signum is None:
        from capslight.training.evaluate import evaluate_after_training

        ev = evaluate_after_training(cfg, module, evaluated, run_dir)
        results["evaluation"] = ev
        results["evaluated_checkpoint"] = evaluated or "the final weights (in memory)"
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


def _timer_ran_out(trainer: Any) -> bool:
    """True when Lightning's Timer (``trainer.max_time``) stopped the fit."""
    clock = time_budget(trainer)
    return clock is not None and clock[0] >= clock[1]


def _say_where(run_dir: Path, results: dict[str, Any]) -> None:
    lines = [f"\n[capslight] run directory: {run_dir}"]
    if results.get("stopped_by") == "max_time":
        steps = results["config"]["trainer"]["max_steps"]
        lines.append(f"[capslight] TIME BUDGET:   trainer.max_time={results['max_time']} reached at step "
                     f"{results['global_step']} of {steps}, evaluated there (a CPU slower than the one a recipe "
                     "was sized for: docs/results/make-train.md, \"On a slower CPU: the time budget\"); "
                     "trainer.max_time=null runs every step")
    if results.get("partial"):
        lines.append(f"[capslight] PARTIAL run:   stopped at step {results['global_step']}"
                     + (f" by {results['stopped_by']}" if results.get("stopped_by") else ""))
    if results.get("resumed_from"):
        lines.append(f"[capslight] resumed from:  {results['resumed_from']}")
    if results.get("best_checkpoint"):
        lines.append(f"[capslight] checkpoint:    {results['best_checkpoint']}")
    if results.get("last_checkpoint"):
        lines.append(f"[capslight] final state:   {results['last_checkpoint']}")
    if results.get("evaluated_checkpoint") and results["evaluated_checkpoint"] != results.get("best_checkpoint"):
        lines.append(f"[capslight] scored:        {results['evaluated_checkpoint']} (evaluation.checkpoint)")
    lines.append(f"[capslight] results:       {run_dir / 'results.json'}")
    if (run_dir / "results.md").exists():
        lines.append(f"[capslight] table:         {run_dir / 'results.md'}")
    if (run_dir / "learning_curve.png").exists():
        lines.append(f"[capslight] learning curve: {run_dir / 'learning_curve.png'}")
    if (run_dir / "figures").exists():
        lines.append(f"[capslight] figures:       {run_dir / 'figures'}")
    if (run_dir / "wandb").exists():
        lines.append(f"[capslight] W&B (offline): {run_dir / 'wandb'}  "
                     f"(upload with `wandb sync {run_dir}/wandb/offline-run-*`)")
    if (run_dir / "csv").exists():
        lines.append(f"[capslight] metrics CSV:   {run_dir / 'csv' / 'metrics.csv'}")
    print("\n".join(lines), flush=True)


@hydra.main(version_base="1.3", config_path=conf_search_path(), config_name="train")
def _hydra_main(cfg: DictConfig) -> float | None:
    results = train(cfg)
    if results.get("stopped_by") in signal.Signals.__members__:  # not "max_time": the budget ends a run normally
        # 128 + signal, the shell's convention (SIGTERM 143: SLURM requeues; SIGINT 130); stops a sweep too
        raise SystemExit(128 + int(signal.Signals[results["stopped_by"]]))
    # The value a Hydra sweeper optimises (`optimized_metric`, a key of the evaluation's flat metrics).
    key = cfg.optimized_metric
    flat = results.get("evaluation", {}).get("flat", {})
    if key is not None and flat and key not in flat:
        log.warning("optimized_metric=%s is not among the evaluation's metrics %s", key, sorted(flat))
    return flat.get(key) if key is not None else None


def main() -> None:
    _hydra_main()


if __name__ == "__main__":
    main()
