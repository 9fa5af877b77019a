"""Training callbacks: the final checkpoint, checkpoint on SIGTERM/SIGINT, correspondence figures, bad-sample
accounting."""

from __future__ import annotations

import logging
import signal
from pathlib import Path

import lightning as L
import numpy as np
import torch
from lightning.pytorch.callbacks import ModelCheckpoint, Timer

from capslight.training.resume import BEST_BEFORE_RESUME_KEY, DATA_FINGERPRINT_KEY

log = logging.getLogger(__name__)


def time_budget(trainer) -> tuple[float, float] | None:
    """``(elapsed, budget)`` seconds of training under ``trainer.max_time`` (Lightning's Timer), None without one."""
    timer = next((cb for cb in trainer.callbacks if isinstance(cb, Timer)), None)
    if timer is None or timer.time_remaining() is None:
        return None
    elapsed = timer.time_elapsed("train")
    return elapsed, elapsed + timer.time_remaining("train")


class FinalCheckpoint(L.Callback):
    """Writes ``last.ckpt`` at the end of fit: the final state, whatever the monitor did.

    (Lightning's ``ModelCheckpoint(save_last=True)`` with a monitor writes ``last`` only together with a new
    best, so ``last.ckpt`` could be hundreds of steps old.)
    """

    def __init__(self, ckpt_dir: str | Path):
        self.ckpt_dir = Path(ckpt_dir)

    def on_train_end(self, trainer, pl_module) -> None:
        if trainer.fast_dev_run:
            return
        trainer.save_checkpoint(self.ckpt_dir / "last.ckpt")


class BestCheckpoint(ModelCheckpoint):
    """Lightning's ``ModelCheckpoint`` (the best by the monitor, and ``last.ckpt`` beside each new best) minus its
    own ``last.ckpt`` at the end of fit, which :class:`FinalCheckpoint` writes: a second writer of that name would
    add a duplicate ``last-v1.ckpt``, which in a run that never validated would pass for the best checkpoint.

    Built with ``enable_version_counter=False``: a run folder is always new (``resume.check_run_dir_is_new``), so a
    checkpoint name already there is this run's own earlier save (``last.ckpt`` of :class:`SignalCheckpoint`), to
    be replaced, not kept beside a ``-v1`` copy.
    """

    def __init__(self, **kwargs):
        super().__init__(enable_version_counter=False, **kwargs)

    def _generate_state_key(self, **kwargs) -> str:
        # Lightning's own class name: a checkpoint's state for it is this one's and back (a resume restores it by
        # this key; resume.best_before_resume reads it)
        return f"{ModelCheckpoint.__qualname__}{kwargs!r}"

    def on_train_end(self, trainer, pl_module) -> None:
        return


class CarryBestBeforeResume(L.Callback):
    """Writes the best checkpoints of the runs before a resume (``resume.best_before_resume``) into every checkpoint
    this run saves, so that a resume of this run still knows them (Lightning's own best restarts in a new folder)."""

    def __init__(self, before: list[dict]):
        self.before = [dict(c) for c in before]

    def on_save_checkpoint(self, trainer, pl_module, checkpoint: dict) -> None:
        checkpoint[BEST_BEFORE_RESUME_KEY] = self.before


class RecordDataFingerprint(L.Callback):
    """Writes the fingerprints of the run's data (``PosePairDataModule.fingerprints``) into every checkpoint it
    saves, so that a resume can tell whether ``data.root`` still holds that data (``resume.check_resume_data``)."""

    def __init__(self, fingerprints: dict[str, str]):
        self.fingerprints = dict(fingerprints)

    def on_save_checkpoint(self, trainer, pl_module, checkpoint: dict) -> None:
        checkpoint[DATA_FINGERPRINT_KEY] = dict(self.fingerprints)


class SignalCheckpoint(L.Callback):
    """Saves ``last.ckpt`` and stops cleanly on SIGTERM or SIGINT (SLURM preemption, Ctrl-C).

    The handler only sets a flag; the checkpoint is written at the next batch boundary, where the training state
    is consistent (a checkpoint written from inside a signal handler could catch an optimizer step half done).
    A second signal while waiting restores the previous handler's behaviour (exit at once). The handler is in
    place from the start of ``fit`` (so a signal during set-up or the sanity check is not fatal either: the run
    stops after its first training batch) until the end of ``fit``.
    """

    def __init__(self, ckpt_dir: str | Path):
        self.ckpt_dir = Path(ckpt_dir)
        self.received: int | None = None
        self.saved = False
        self._previous: dict[int, object] = {}

    def _handler(self, signum, frame):
        if self.received is not None:  # second signal: give up waiting
            prev = self._previous.get(signum)
            if callable(prev):
                prev(signum, frame)
            raise KeyboardInterrupt
        self.received = signum
        log.warning("received %s: saving a checkpoint at the end of this batch", signal.Signals(signum).name)

    def on_fit_start(self, trainer, pl_module) -> None:
        import threading

        if threading.current_thread() is not threading.main_thread():
            return
        for s in (signal.SIGTERM, signal.SIGINT):
            self._previous[s] = signal.getsignal(s)
            signal.signal(s, self._handler)

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        if self.received is None:
            return
        self._save(trainer)
        trainer.should_stop = True

    def _save(self, trainer) -> None:
        path = self.ckpt_dir / "last.ckpt"
        trainer.save_checkpoint(path)
        self.saved = True
        log.warning("saved %s at step %d after %s; stopping", path, trainer.global_step,
                    signal.Signals(self.received).name)
        print(f"[capslight] {signal.Signals(self.received).name}: checkpoint saved to {path} "
              f"(step {trainer.global_step}); resume with ckpt_path={path}", flush=True)

    def on_exception(self, trainer, pl_module, exception: BaseException) -> None:
        # Lightning's own SIGTERM handling raises SIGTERMException at the next batch end (after the save above) or
        # inside a validation (before it): save there too; train() turns the exception into a partial result.
        if self.received is not None and not self.saved:
            self._save(trainer)

    def teardown(self, trainer, pl_module, stage: str) -> None:
        for s, h in self._previous.items():
            signal.signal(s, h)
        self._previous.clear()


def correspondence_figure(batch: dict, out: dict, index: int = 0, max_points: int = 40):
    """A figure like the paper's Figs. 1-2: queries in image 0, predicted matches and GT epipolar lines in image 1."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from capslight.data.transforms import IMAGENET_MEAN, IMAGENET_STD
    from capslight.geometry import epipolar_lines

    def to_img(t: torch.Tensor) -> np.ndarray:
        mean = torch.tensor(IMAGENET_MEAN, device=t.device).view(3, 1, 1)
        std = torch.tensor(IMAGENET_STD, device=t.device).view(3, 1, 1)
        return (t.float() * std + mean).clamp(0, 1).permute(1, 2, 0).cpu().numpy()

    im0, im1 = to_img(batch["image0"][index]), to_img(batch["image1"][index])
    h, w = im0.shape[:2]
    valid = batch["query_mask"][index].cpu().numpy()
    sel = np.flatnonzero(valid)[:max_points]
    q0 = batch["query0"][index].float().cpu().numpy()[sel]
    p1 = out["xy1_f"][index].detach().float().cpu().numpy()[sel]
    lines = epipolar_lines(batch["F"][index : index + 1].float(), batch["query0"][index : index + 1].float())
    lines = lines[0].cpu().numpy()[sel]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    colors = plt.cm.hsv(np.linspace(0, 1, max(len(sel), 1), endpoint=False))
    axes[0].imshow(im0)
    axes[0].scatter(q0[:, 0], q0[:, 1], c=colors, s=12)
    axes[0].set_title("queries (image 0)")
    axes[1].imshow(im1)
    xs = np.array([-0.5, w - 0.5])
    for (a, b, c), col in zip(lines, colors):
        if abs(b) > 1e-9:
            axes[1].plot(xs, -(a * xs + c) / b, color=col, lw=0.6, alpha=0.7)
    axes[1].scatter(p1[:, 0], p1[:, 1], c=colors, s=12, marker="x")
    axes[1].set_title("fine predictions and GT epipolar lines (image 1)")
    for ax in axes:
        ax.set_xlim(-0.5, w - 0.5)
        ax.set_ylim(h - 0.5, -0.5)
        ax.axis("off")
    fig.tight_layout()
    return fig


class CorrespondenceFigures(L.Callback):
    """Every ``every_n_steps`` training steps (and after each validation) saves and logs a correspondence figure."""

    def __init__(self, out_dir: str | Path, every_n_steps: int):
        self.out_dir = Path(out_dir)
        self.every = max(1, int(every_n_steps))

    def _emit(self, trainer, batch_out, tag: str) -> None:
        import matplotlib.pyplot as plt

        if batch_out is None or not trainer.is_global_zero:
            return
        fig = correspondence_figure(*batch_out)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        path = self.out_dir / f"{tag}_step{trainer.global_step:07d}.png"
        fig.savefig(path, dpi=80)
        plt.close(fig)
        for lg in trainer.loggers:
            if type(lg).__name__ == "WandbLogger":
                lg.log_image(key=f"figures/{tag}", images=[str(path)], step=trainer.global_step)

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        if trainer.global_step % self.every == 0 and trainer.global_step > 0:
            self._emit(trainer, getattr(pl_module, "_last_train", None), "train")

    def on_validation_epoch_end(self, trainer, pl_module) -> None:
        if not trainer.sanity_checking:
            self._emit(trainer, getattr(pl_module, "_last_val", None), "val")


class BadSampleMonitor(L.Callback):
    """Logs how many samples the data pipeline skipped as bad (corrupt image, NaN pose, ...)."""

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        dm = trainer.datamodule
        n = getattr(dm, "bad_samples", None)
        if n is not None and trainer.global_step % max(1, trainer.log_every_n_steps) == 0:
            pl_module.log("data/bad_samples", float(n() if callable(n) else n), batch_size=1)
